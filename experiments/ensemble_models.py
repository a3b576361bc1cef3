"""Average several trained BC models into one fused ONNX graph (an ensemble: of DAgger rounds, or of nets trained
on the same data from different initialisation seeds).

    python experiments/ensemble_models.py OUT_DIR MODEL_DIR [MODEL_DIR ...]

OUT_DIR becomes a BC model directory (``bc.onnx`` + the first model's ``dcm/model.json`` and
``w/model.json``) whose xi_ref and W_ref are the means of the members' outputs (``bipedbc reproduce --ensemble K``
builds the same for every round); evaluate it with
``bipedbc evaluate --controllers bc --model OUT_DIR --parts pulses,ramps --out DIR``. Measured (docs/bc.md): DAgger
rounds 1-3 averaged were 1 N weaker than round 1 alone on several pulses ("Tried and not used"); three
initialisation seeds on one dataset averaged lose the members' weak cells at the push points ("The operator against
moments"). All members must take the same inputs and window.
"""

from __future__ import annotations

import sys
from pathlib import Path

from bipedbc.core.errors import BipedbcError
from bipedbc.learning.onnx_check import export_ensemble_and_check


def main() -> None:
    if len(sys.argv) < 3:
        sys.exit(__doc__)
    out, dirs = Path(sys.argv[1]), [Path(d) for d in sys.argv[2:]]
    try:
        r = export_ensemble_and_check(out, dirs)
    except BipedbcError as e:
        sys.exit(f"ensemble_models: {e}")
    print(f"wrote {r['onnx']} (mean of {len(dirs)} models; ONNX agrees with PyTorch to {r['max_abs_diff']:.1e})")


if __name__ == "__main__":
    main()
