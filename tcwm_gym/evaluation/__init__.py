"""Held-out evaluation of trained world models (``tcwm eval``).

Modules, in the order :func:`~tcwm_gym.evaluation.evaluate.evaluate` (all of ``tcwm eval``) uses them:

* ``heldout``: the validation episodes, probe-training frames and rollout windows scored;
* ``rollout``: the validation pass (encode held-out episodes, roll the model out open loop);
* ``metrics`` / ``probes``: normalised latent error, SSIM / PSNR, utilisation; ridge probes;
* ``checks``: the paper's assumption checks A1 (sensitivity), A2 (geometry), A4 (partial alignment);
* ``perturb`` / ``robustness``: pixel noise and colour jitter, and the rollouts re-run under them;
* ``report`` / ``figures`` / ``check_figures``: the CSV / JSON files and the PNG figures;
* ``visual``: training of the visualisation-only pixel decoder (called by ``tcwm train``).

Import from the modules themselves, e.g. ``from tcwm_gym.evaluation.evaluate import evaluate``;
this package imports nothing, so loading one module does not load the others.
"""
