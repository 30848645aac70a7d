# Only chapters that exist are listed.
format: jb-book
root: book/intro
parts:
  - caption: Back matter
    chapters:
      - file: book/bibliography
