# Local hooks only (the tools of .venv, no hook repositories to download): install them into
# .git/hooks with `.venv/bin/pre-commit install` (after `make venv`); run them all by hand with
# `.venv/bin/pre-commit run --all-files`. The same checks as `make lint`.
repos:
  - repo: local
    hooks:
      - id: ruff
        name: ruff check
        entry: .venv/bin/ruff check --force-exclude
        language: system
        types_or: [python, pyi]
        require_serial: true
      - id: mypy
        name: mypy
        # the files and the strictness are in pyproject.toml ([tool.mypy])
        entry: .venv/bin/mypy
        language: system
        types_or: [python, pyi]
        pass_filenames: false
        require_serial: true
