# Only chapters that exist are listed.
format: jb-book
root: book/intro
parts:
  - caption: "Chapter 2: Occupancy grid mapping"
    chapters:
      - file: book/mapping/index
        sections:
          - file: book/mapping/inference
          - file: book/mapping/experiments
  - caption: "Chapter 3: Mutual localization"
    chapters:
      - file: book/mutloc/index
      - file: book/mutloc/experiments
  - caption: "Chapter 4: Occlusion-aware localization"
    chapters:
      - file: book/occlusion/index
        sections:
          - file: book/occlusion/association
          - file: book/occlusion/localization
  - caption: "Chapter 5: Does deep RL learn to navigate?"
    chapters:
      - file: book/nav/index
      - file: book/nav/experiments
  - caption: "Chapter 6: Goal-conditioned RL without goal rewards"
    chapters:
      - file: book/gcrl/index
      - file: book/gcrl/fetch
  - caption: "Chapter 7: The hierarchical hybrid"
    chapters:
      - file: book/hybrid/index
  - caption: API reference
    chapters:
      - file: book/api/index
        sections:
          - file: book/api/ground
          - file: book/api/intro
          - file: book/api/mapping
          - file: book/api/mutloc
          - file: book/api/occlusion
          - file: book/api/nav
          - file: book/api/gcrl
          - file: book/api/hybrid
          - file: book/api/cli
  - caption: Back matter
    chapters:
      - file: book/figures
      - file: book/bibliography
