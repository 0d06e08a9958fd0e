# The same checks as .ci/run, with the tools of the environment (pip install -e '.[test]').
repos:
  - repo: local
    hooks:
      - id: ruff
        name: ruff check
        entry: ruff check
        language: system
        types: [python]
      - id: ruff-format
        name: ruff format --check
        entry: ruff format --check
        language: system
        types: [python]
      - id: mypy
        name: mypy
        entry: mypy
        language: system
        pass_filenames: false
        types: [python]
      - id: import-linter
        name: lint-imports
        entry: lint-imports
        language: system
        pass_filenames: false
        types: [python]
