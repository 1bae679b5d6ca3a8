site_name: vpp
site_description: Learned next-best-view planning for agricultural robots, on TorchRL
theme:
  name: material
  features:
    - navigation.sections
nav:
  - Home: index.md
  - Concepts:
      - The world and the belief: concepts/world.md
      - The camera: concepts/camera.md
      - The environment: concepts/environment.md
      - The observation map: concepts/observation-map.md
      - Networks and learning: concepts/learning.md
      - Evaluation: concepts/evaluation.md
      - The robot-arm environment: concepts/arm.md
  - Results: results.md
  - Architecture: architecture.md
  - Performance: performance.md
markdown_extensions:
  - tables
  - admonition
  - pymdownx.superfences
