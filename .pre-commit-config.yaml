# pre-commit install; the same checks as `ruff check .` and `ruff format --check .`
repos:
  - repo: https://github.com/astral-sh/ruff-pre-commit
    rev: v0.17.7
    hooks:
      - id: ruff
      - id: ruff-format
