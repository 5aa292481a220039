"""Pre-training of the ambient (transfer) and flash (capture) priors on procedural SVBRDFs.

``swatch pretrain CONFIG.yaml [--resume]`` runs :func:`swatch.train.pretrain.loop.pretrain`
with a :class:`~swatch.train.pretrain.config.PretrainConfig`. Data are generated on the fly
from seeds that are a pure function of (run seed, step, rank) (:mod:`.data`), so a resumed run
sees exactly the materials it would have seen; model, Adam state, RNG state and step are
checkpointed together (:mod:`.checkpoint`: safetensors + JSON, never pickle). Validation uses
procedural materials whose seeds lie in a range training never draws. Runs on one process or
many with ``torchrun`` (gloo on CPU, NCCL on GPU).
"""
