"""Open Inference Protocol (KServe "v2" REST) tensor codec: plain Python + numpy.

This module knows nothing about HTTP or models. It turns a request body (JSON, optionally followed
by raw tensors of the binary tensor extension) into named numpy arrays checked against a model's
declared inputs, and turns output arrays back into a response body. Every problem with a request
raises ProtocolError with an HTTP status and a message a client author can act on.

Conventions (issue 8, tensor contract):
- JSON tensor data is row-major, flat or nested; BYTES elements are strings.
- Binary tensor extension: an input with "parameters": {"binary_data_size": n} takes its n bytes,
  little-endian, from the part of the body after the JSON header, in the order of the inputs; the
  JSON header length is given by the Inference-Header-Content-Length HTTP header. BYTES elements
  are encoded as a 4-byte little-endian length followed by the bytes.
- Outputs are sent binary when the request asks for it per output ("parameters": {"binary_data":
  true}) or for all outputs ("parameters": {"binary_data_output": true}).
"""

import json
import math
import struct

import numpy as np

# Datatype names of the protocol and their little-endian numpy types. BYTES has no fixed size.
DTYPES = {
    "BOOL": np.dtype("?"),
    "UINT8": np.dtype("<u1"),
    "UINT16": np.dtype("<u2"),
    "UINT32": np.dtype("<u4"),
    "UINT64": np.dtype("<u8"),
    "INT8": np.dtype("<i1"),
    "INT16": np.dtype("<i2"),
    "INT32": np.dtype("<i4"),
    "INT64": np.dtype("<i8"),
    "FP16": np.dtype("<f2"),
    "FP32": np.dtype("<f4"),
    "FP64": np.dtype("<f8"),
    "BYTES": None,
}


class ProtocolError(Exception):
    """A request the server refuses; status is the HTTP status to answer with (4xx)."""

    def __init__(self, status, message):
        super().__init__(message)
        self.status = status
        self.message = message


class TensorSpec:
    """One declared input or output: name, datatype and shape (-1 for a variable dimension)."""

    def __init__(self, name, datatype, shape, optional=False):
        if datatype not in DTYPES:
            raise ValueError(f"unknown datatype {datatype}")
        self.name = name
        self.datatype = datatype
        self.shape = list(shape)
        self.optional = optional

    def metadata(self):
        entry = {"name": self.name, "datatype": self.datatype, "shape": self.shape}
        if self.optional:
            entry["optional"] = True
        return entry

    def shape_matches(self, shape):
        return len(shape) == len(self.shape) and all(
            want < 0 or want == got for want, got in zip(self.shape, shape))


def _check_shape_field(name, shape):
    if not isinstance(shape, list) or not all(
            isinstance(d, int) and not isinstance(d, bool) and d >= 0 for d in shape):
        raise ProtocolError(400, f"input '{name}': 'shape' must be a list of non-negative "
                            f"integers, got {json.dumps(shape)}")
    return shape


def _element_count(shape):
    return math.prod(shape) if shape else 1


def _bytes_from_binary(name, raw, count):
    """Splits a binary BYTES tensor (4-byte little-endian length + data per element)."""
    items, offset = [], 0
    for _ in range(count):
        if offset + 4 > len(raw):
            raise ProtocolError(400, f"input '{name}': BYTES data ends inside an element length")
        (length,) = struct.unpack_from("<I", raw, offset)
        offset += 4
        if offset + length > len(raw):
            raise ProtocolError(400, f"input '{name}': BYTES element of {length} bytes runs past "
                                f"the end of its binary_data_size")
        items.append(bytes(raw[offset:offset + length]))
        offset += length
    if offset != len(raw):
        raise ProtocolError(400, f"input '{name}': {len(raw) - offset} bytes left over after "
                            f"{count} BYTES elements")
    return np.array(items, dtype=object)


def _bytes_from_json(name, data, count):
    flat = data
    while flat and isinstance(flat, list) and isinstance(flat[0], list):
        flat = [x for sub in flat for x in (sub if isinstance(sub, list) else [sub])]
    if not isinstance(flat, list) or not all(isinstance(x, str) for x in flat):
        raise ProtocolError(400, f"input '{name}': BYTES data must be a list of strings")
    if len(flat) != count:
        raise ProtocolError(400, f"input '{name}': shape holds {count} elements but 'data' has "
                            f"{len(flat)}")
    return np.array([x.encode("utf-8") for x in flat], dtype=object)


def _numeric_from_json(name, datatype, data, shape):
    count = _element_count(shape)
    try:
        arr = np.array(data)
    except ValueError as err:  # ragged nesting
        raise ProtocolError(400, f"input '{name}': 'data' is not a regular array ({err})") from None
    kind = arr.dtype.kind
    if datatype == "BOOL":
        ok = kind == "b" or (arr.size == 0)
    else:
        # Python's json gives bool for true/false; those are not numbers of a numeric tensor.
        ok = kind in "iuf" or (arr.size == 0)
    if not ok:
        raise ProtocolError(400, f"input '{name}': 'data' must hold {datatype} values "
                            f"(numbers{' or booleans' if datatype == 'BOOL' else ''}), not "
                            f"{'strings' if kind in 'US' else 'mixed values'}")
    if arr.size != count:
        raise ProtocolError(400, f"input '{name}': shape {shape} holds {count} elements but "
                            f"'data' has {arr.size}")
    if datatype != "BOOL" and kind == "f" and DTYPES[datatype].kind in "iu":
        if not np.all(np.isfinite(arr)) or not np.all(arr == np.round(arr)):
            raise ProtocolError(400, f"input '{name}': {datatype} data must be integers")
    return arr.astype(DTYPES[datatype]).reshape(shape)


def parse_request(body, header_length, specs):
    """Decodes an inference request.

    body: the whole HTTP body (bytes). header_length: the Inference-Header-Content-Length value
    (int) or None when the body is pure JSON. specs: {name: TensorSpec} of the model's inputs.
    Returns (inputs, request) with inputs {name: np.ndarray} (BYTES as an object array of bytes)
    and request the decoded JSON object. Raises ProtocolError.
    """
    if header_length is None:
        header_length = len(body)
    if header_length < 0 or header_length > len(body):
        raise ProtocolError(400, f"Inference-Header-Content-Length {header_length} is outside the "
                            f"body of {len(body)} bytes")
    try:
        request = json.loads(bytes(body[:header_length]).decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as err:
        raise ProtocolError(400, f"request body is not valid JSON: {err}") from None
    if not isinstance(request, dict):
        raise ProtocolError(400, "request must be a JSON object with an 'inputs' list")
    entries = request.get("inputs")
    if not isinstance(entries, list) or not entries:
        raise ProtocolError(400, "request must have a non-empty 'inputs' list")

    binary = memoryview(body)[header_length:]
    offset = 0
    inputs = {}
    for entry in entries:
        if not isinstance(entry, dict) or not isinstance(entry.get("name"), str):
            raise ProtocolError(400, "every entry of 'inputs' must be an object with a 'name'")
        name = entry["name"]
        if name in inputs:
            raise ProtocolError(400, f"input '{name}' appears twice")
        spec = specs.get(name)
        if spec is None:
            raise ProtocolError(400, f"unexpected input '{name}'; this model takes "
                                f"{', '.join(sorted(specs))}")
        datatype = entry.get("datatype")
        if datatype not in DTYPES:
            raise ProtocolError(400, f"input '{name}': unknown datatype {json.dumps(datatype)}")
        if datatype != spec.datatype:
            raise ProtocolError(400, f"input '{name}': datatype {datatype} does not match the "
                                f"model's {spec.datatype}")
        shape = _check_shape_field(name, entry.get("shape"))
        if not spec.shape_matches(shape):
            raise ProtocolError(400, f"input '{name}': shape {shape} does not match the model's "
                                f"{spec.shape} (-1 = any size)")
        params = entry.get("parameters") or {}
        if not isinstance(params, dict):
            raise ProtocolError(400, f"input '{name}': 'parameters' must be an object")
        count = _element_count(shape)
        if "binary_data_size" in params:
            size = params["binary_data_size"]
            if not isinstance(size, int) or isinstance(size, bool) or size < 0:
                raise ProtocolError(400, f"input '{name}': binary_data_size must be a "
                                    f"non-negative integer")
            if "data" in entry:
                raise ProtocolError(400, f"input '{name}' has both 'data' and binary_data_size")
            if offset + size > len(binary):
                raise ProtocolError(400, f"input '{name}': binary payload truncated: needs bytes "
                                    f"{offset}..{offset + size} after the JSON header but only "
                                    f"{len(binary)} were sent")
            raw = binary[offset:offset + size]
            offset += size
            if datatype == "BYTES":
                inputs[name] = _bytes_from_binary(name, raw, count).reshape(shape)
            else:
                dtype = DTYPES[datatype]
                if size != count * dtype.itemsize:
                    raise ProtocolError(400, f"input '{name}': binary_data_size {size} does not "
                                        f"match shape {shape} of {datatype} "
                                        f"({count * dtype.itemsize} bytes)")
                inputs[name] = np.frombuffer(raw, dtype=dtype).reshape(shape).copy()
        else:
            if "data" not in entry:
                raise ProtocolError(400, f"input '{name}' has neither 'data' nor "
                                    f"parameters.binary_data_size")
            if datatype == "BYTES":
                inputs[name] = _bytes_from_json(name, entry["data"], count).reshape(shape)
            else:
                inputs[name] = _numeric_from_json(name, datatype, entry["data"], shape)
    if offset != len(binary):
        raise ProtocolError(400, f"{len(binary) - offset} bytes after the JSON header are not "
                            f"claimed by any input's binary_data_size")
    missing = [n for n, s in specs.items() if not s.optional and n not in inputs]
    if missing:
        raise ProtocolError(400, f"missing input(s) {', '.join(missing)}")
    return inputs, request


def requested_outputs(request, output_specs):
    """Returns [(name, binary)] for the outputs to send, in the model's order unless the request
    lists outputs. Raises ProtocolError on an unknown output name."""
    params = request.get("parameters") or {}
    if not isinstance(params, dict):
        raise ProtocolError(400, "request 'parameters' must be an object")
    all_binary = params.get("binary_data_output") is True
    wanted = request.get("outputs")
    if wanted is None or wanted == []:  # none listed: all of them
        return [(spec.name, all_binary) for spec in output_specs]
    if not isinstance(wanted, list):
        raise ProtocolError(400, "'outputs' must be a list")
    names = {spec.name for spec in output_specs}
    result = []
    for entry in wanted:
        if not isinstance(entry, dict) or not isinstance(entry.get("name"), str):
            raise ProtocolError(400, "every entry of 'outputs' must be an object with a 'name'")
        if entry["name"] not in names:
            raise ProtocolError(400, f"unknown output '{entry['name']}'; this model gives "
                                f"{', '.join(sorted(names))}")
        out_params = entry.get("parameters") or {}
        if not isinstance(out_params, dict):
            raise ProtocolError(400, f"output '{entry['name']}': 'parameters' must be an object")
        binary = out_params.get("binary_data")
        result.append((entry["name"], all_binary if binary is None else binary is True))
    return result


def _bytes_to_binary(arr):
    parts = []
    for item in arr.reshape(-1):
        data = item if isinstance(item, bytes) else str(item).encode("utf-8")
        parts.append(struct.pack("<I", len(data)) + data)
    return b"".join(parts)


def encode_response(model_name, request_id, outputs, selection, output_specs):
    """Builds the response body.

    outputs: {name: np.ndarray}; selection: [(name, binary)] from requested_outputs.
    Returns (body bytes, header_length or None when the body is pure JSON).
    """
    dtypes = {spec.name: spec.datatype for spec in output_specs}
    entries, chunks = [], []
    for name, binary in selection:
        datatype = dtypes[name]
        arr = outputs[name]
        entry = {"name": name, "datatype": datatype, "shape": [int(d) for d in arr.shape]}
        if binary:
            raw = (_bytes_to_binary(arr) if datatype == "BYTES" else
                   np.ascontiguousarray(arr, dtype=DTYPES[datatype]).tobytes())
            entry["parameters"] = {"binary_data_size": len(raw)}
            chunks.append(raw)
        elif datatype == "BYTES":
            entry["data"] = [x.decode("utf-8", "replace") if isinstance(x, bytes) else str(x)
                             for x in arr.reshape(-1)]
        else:
            flat = np.asarray(arr, dtype=DTYPES[datatype]).reshape(-1)
            if flat.dtype.kind == "f" and not np.all(np.isfinite(flat)):
                raise ProtocolError(500, f"output '{name}' holds non-finite values, which JSON "
                                    f"cannot carry; ask for binary output")
            # float32 → Python float keeps the exact value; repr gives the shortest round-trip.
            entry["data"] = flat.tolist()
        entries.append(entry)
    response = {"model_name": model_name, "model_version": "1", "outputs": entries}
    if request_id is not None:
        response["id"] = request_id
    header = json.dumps(response, separators=(",", ":")).encode("utf-8")
    if not chunks:
        return header, None
    return header + b"".join(chunks), len(header)
