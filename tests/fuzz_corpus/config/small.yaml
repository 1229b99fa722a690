run:
  seed: 7
  resolution: 128
  max_views: 2
views:
  tau: 0.4
fusion:
  points: 20000

--8<-- set
sampler.steps=4
export.faces=1500
run.method=sdedit
