"""Our primal-dual predictor-corrector interior point method (the paper's method).

Two drivers, each a short loop of named steps over a run state: serial (one NLP) and batched
(B NLPs of one structure at once). The rules they share, written once for floats and arrays:
rules (sigma and its target, the mu updates, tau, the regularisation sequence, the filter's
tests, the stall test); the parts of the serial iteration: state, mehrotra, filter, kkt_system;
the batched linear algebra and its optional C kernel (_batch_ldl.c): linalg; the options,
results and the batched problem's protocol: interface; the warm start's active_set phase,
polish, restoration. docs/ipm.md.
"""
