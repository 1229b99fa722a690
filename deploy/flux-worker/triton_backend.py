"""Triton Inference Server python-backend adapter: serves one of the worker's models (the same
code as server.py, minus the HTTP layer, which Triton provides) as a Triton model.

Each triton/model_repository/NAME/1/model.py imports TritonPythonModel from here. The model to
build is the Triton model's name; config.pbtxt parameters choose the weights and options:
  flux_model (default black-forest-labs/FLUX.1-Depth-dev), normals_model (default
  GonzaloMG/marigold-e2e-ft-normals), quantize (none|int8), cpu_offload (0|1),
  normals_dtype (fp32|bf16|fp16), processing_resolution (768), stand_in (0|1).
Triton checks names, datatypes and shapes against config.pbtxt; the model adds the contract's
own checks (sizes multiple of 8, token counts, sigma range) and answers a TritonError for them.
Each Triton model is its own instance, so flux_velocity does not see flux_text_encode's prompt
cache: a velocity call naming a prompt_id is refused, and the client then sends the embeddings
with every call (remote_backend.hpp).

NOT RUN in this project's CI (no Triton there).
"""

import json

import triton_python_backend_utils as pb_utils  # provided by Triton's python backend


class TritonPythonModel:
    def initialize(self, args):
        config = json.loads(args["model_config"])
        name = config["name"]
        params = {k: v.get("string_value", "") for k, v in config.get("parameters", {}).items()}
        if args.get("model_instance_kind") == "GPU":
            device = f"cuda:{args['model_instance_device_id']}"
        else:
            device = "cpu"
        if params.get("stand_in", "0") == "1":
            import standin

            self.model = standin.build()[name]
        elif name == "normals":
            import models_marigold

            self.model = models_marigold.build(
                params.get("normals_model", "GonzaloMG/marigold-e2e-ft-normals"), device,
                params.get("normals_dtype", "fp32"),
                int(params.get("processing_resolution", "768")))[name]
        else:
            import models_flux

            self.model = models_flux.build(
                params.get("flux_model", "black-forest-labs/FLUX.1-Depth-dev"), device,
                params.get("quantize", "none"), params.get("cpu_offload", "0") == "1",
                [name])[name]

    def execute(self, requests):
        responses = []
        for request in requests:
            try:
                inputs = {}
                for spec in self.model.input_order:
                    tensor = pb_utils.get_input_tensor_by_name(request, spec.name)
                    if tensor is not None:
                        inputs[spec.name] = tensor.as_numpy()
                outputs = self.model.infer(inputs)
                responses.append(pb_utils.InferenceResponse(output_tensors=[
                    pb_utils.Tensor(spec.name, outputs[spec.name])
                    for spec in self.model.outputs if spec.name in outputs]))
            except Exception as err:  # one bad request must not fail the others of the batch
                message = getattr(err, "message", None) or f"{type(err).__name__}: {err}"
                responses.append(pb_utils.InferenceResponse(
                    output_tensors=[], error=pb_utils.TritonError(message)))
        return responses
