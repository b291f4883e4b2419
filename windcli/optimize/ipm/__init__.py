"""Our primal-dual predictor-corrector interior point method (the paper's method).

serial (one NLP), batched (B NLPs of one structure at once), the rules they share (state,
mehrotra, filter, kkt_system), the warm start's active_set phase, polish, restoration, and the
batched L D L^T's optional C kernel (_batch_ldl.c). docs/ipm.md.
"""
