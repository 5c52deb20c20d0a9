%YAML 1.1
---
ANONYMOUS:
  Belos:
    Num Blocks: 40
    Convergence Tolerance: 1.0e-8
  MueLu:
    verbosity: none
    'aggregation: drop tol': 0.02
    'smoother: params':
      'chebyshev: degree': 3
...
