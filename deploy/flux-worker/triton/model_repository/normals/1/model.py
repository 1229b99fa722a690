"""Triton python-backend entry point of the elevate3d worker model 'normals'."""
import os
import sys

# The worker's code lives four levels up (deploy/flux-worker); ELEVATE3D_WORKER_DIR overrides.
_HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.environ.get("ELEVATE3D_WORKER_DIR",
                                  os.path.normpath(os.path.join(_HERE, "..", "..", "..", ".."))))

from triton_backend import TritonPythonModel  # noqa: E402,F401
