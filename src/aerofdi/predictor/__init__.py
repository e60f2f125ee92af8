"""The physics-guided predictor (paper section 3.3): sensor estimates from actuator inputs and physics.

- `params`: the typed `predictor:` section and its variants.
- `data`: hybrid inputs (Eq. 7) and training windows.
- `loss`: MSE, physics deviation, R_mono (Eq. 10-14), the prior check: pure torch/numpy.
- `model`: the networks and the Predictor a diagnosis runs, saving and loading (torch only).
- `module`: the LightningModule and DataModule that train it.
- `train`: `train_predictor`, the whole training run.
- `predict`: whole-recording prediction for the residual stage.
- `metrics`: RMSE per sensor and physical inconsistency.

Importing this package is cheap; torch and Lightning load with the submodules that need them.
"""

from aerofdi.predictor.params import PredictorParams

__all__ = ["PredictorParams"]
