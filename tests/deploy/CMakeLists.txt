# Tests of the GPU worker (deploy/flux-worker) with its stand-in models (issue 8).
