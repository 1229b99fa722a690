#!/usr/bin/env python3
"""Writes the Triton model repository (model_repository/NAME/config.pbtxt and 1/model.py) from
the tensor contract, so that the Triton layout cannot drift from what server.py serves.

  python3 make_repository.py [--out model_repository] [--quantize int8] [--stand-in]

Run with the same python3 + numpy as the worker; the checked-in model_repository/ is its output
with the defaults.
"""

import argparse
import os
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.dirname(HERE))

import contract  # noqa: E402
import standin  # noqa: E402

TRITON_TYPES = {"FP32": "TYPE_FP32", "BYTES": "TYPE_STRING"}

MODEL_PY = '''"""Triton python-backend entry point of the elevate3d worker model '{name}'."""
import os
import sys

# The worker's code lives four levels up (deploy/flux-worker); ELEVATE3D_WORKER_DIR overrides.
_HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.environ.get("ELEVATE3D_WORKER_DIR",
                                  os.path.normpath(os.path.join(_HERE, "..", "..", "..", ".."))))

from triton_backend import TritonPythonModel  # noqa: E402,F401
'''


def tensor_block(kind, specs):
    entries = []
    for spec in specs:
        dims = ", ".join(str(d) for d in spec.shape)
        optional = "\n    optional: true" if getattr(spec, "optional", False) else ""
        entries.append(f"  {{\n    name: \"{spec.name}\"\n    data_type: "
                       f"{TRITON_TYPES[spec.datatype]}\n    dims: [ {dims} ]{optional}\n  }}")
    return f"{kind} [\n" + ",\n".join(entries) + "\n]\n"


def config_text(model, params):
    # max_batch_size 0: the contract's shapes carry their own batch dimension of 1.
    lines = [f"name: \"{model.name}\"", "backend: \"python\"", "max_batch_size: 0", ""]
    text = "\n".join(lines) + "\n"
    text += tensor_block("input", model.input_order)
    text += tensor_block("output", model.outputs)
    text += "\ninstance_group [\n  {\n    count: 1\n    kind: KIND_GPU\n  }\n]\n"
    for key, value in params.items():
        text += (f"\nparameters: {{\n  key: \"{key}\"\n"
                 f"  value: {{ string_value: \"{value}\" }}\n}}\n")
    return text


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", default=os.path.join(HERE, "model_repository"))
    parser.add_argument("--quantize", choices=["none", "int8"], default="none")
    parser.add_argument("--stand-in", action="store_true")
    args = parser.parse_args()
    # The stand-ins declare exactly the FLUX.1-Depth-dev / Marigold tensors (C = 16, K = 128,
    # L = 512, D = 4096, P = 768), so their specs are the real models' too.
    for name, model in standin.build().items():
        params = {"stand_in": "1" if args.stand_in else "0"}
        if name.startswith("flux_"):
            params.update(flux_model="black-forest-labs/FLUX.1-Depth-dev",
                          quantize=args.quantize, cpu_offload="0")
        else:
            params.update(normals_model="GonzaloMG/marigold-e2e-ft-normals",
                          normals_dtype="fp32", processing_resolution="768")
        folder = os.path.join(args.out, name)
        os.makedirs(os.path.join(folder, "1"), exist_ok=True)
        with open(os.path.join(folder, "config.pbtxt"), "w") as out:
            out.write(config_text(model, params))
        with open(os.path.join(folder, "1", "model.py"), "w") as out:
            out.write(MODEL_PY.format(name=name))
    assert sorted(standin.build()) == sorted(contract.NAMES)
    print(f"wrote {len(contract.NAMES)} models to {args.out}")


if __name__ == "__main__":
    main()
