"""Average several trained BC models into one fused ONNX graph (an ensemble: of DAgger rounds, or of nets trained
on the same data from different initialisation seeds).

    python experiments/ensemble_models.py OUT_DIR MODEL_DIR [MODEL_DIR ...]

OUT_DIR becomes a BC model directory (``bc.onnx`` + the first model's ``dcm/model.json`` and
``w/model.json``) whose xi_ref and W_ref are the means of the members' outputs; evaluate it with
``bipedbc evaluate --controllers bc --model OUT_DIR --parts pulses,ramps --out DIR``. Measured (docs/bc.md): DAgger
rounds 1-3 averaged were 1 N weaker than round 1 alone on several pulses ("Tried and not used"); three
initialisation seeds on one dataset averaged lose the members' weak cells at the push points ("The operator against
moments"). All members must take the same inputs and window.
"""

from __future__ import annotations

import shutil
import sys
import warnings
from pathlib import Path

import torch

from bipedbc.learning.artifact import _Fused, load_net


class MeanOfMembers(torch.nn.Module):
    def __init__(self, members: list[torch.nn.Module]):
        super().__init__()
        self.members = torch.nn.ModuleList(members)

    def forward(self, x):
        outs = [m(x) for m in self.members]
        return sum(o[0] for o in outs) / len(outs), sum(o[1] for o in outs) / len(outs)


def main() -> None:
    if len(sys.argv) < 3:
        sys.exit(__doc__)
    out, dirs = Path(sys.argv[1]), [Path(d) for d in sys.argv[2:]]
    nets = [(load_net(d / "dcm"), load_net(d / "w")) for d in dirs]
    shapes = {(dcm.window, dcm.arch.inputs, w.window, w.arch.inputs) for dcm, w in nets}
    if len(shapes) != 1:
        sys.exit(f"ensemble_models: members differ in window or inputs: {sorted(shapes)}")
    for n in ("dcm", "w"):
        (out / n).mkdir(parents=True, exist_ok=True)
        shutil.copy2(dirs[0] / n / "model.json", out / n / "model.json")
    model = MeanOfMembers([_Fused(dcm, w).eval() for dcm, w in nets]).eval()
    dcm0 = nets[0][0]
    dummy = torch.zeros(1, dcm0.window, dcm0.arch.n_features)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        torch.onnx.export(model, (dummy,), str(out / "bc.onnx"), input_names=["window"],
                          output_names=["xi_ref", "W_ref"], opset_version=17, dynamo=False,
                          dynamic_axes={"window": {0: "batch"}, "xi_ref": {0: "batch"}, "W_ref": {0: "batch"}})
    print(f"wrote {out / 'bc.onnx'} (mean of {len(dirs)} models)")


if __name__ == "__main__":
    main()
