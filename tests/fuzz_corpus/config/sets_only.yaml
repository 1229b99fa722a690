
--8<-- set
views.tau=0.25
run.backend=remote
run.endpoint=http://127.0.0.1:9
sampler.steps=backend
