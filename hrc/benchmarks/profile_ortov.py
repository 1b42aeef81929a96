"""Times one ONNX model on onnxruntime's OpenVINO execution provider; run by ``hrc bench
profile --levers --ortov-python PY`` as ``PY profile_ortov.py MODEL INPUTS.npz THREADS CALLS``.

It runs in another interpreter (a venv with ``onnxruntime-openvino``, whose module is also
named ``onnxruntime``), so it imports nothing of the product: numpy and onnxruntime only.
Prints one JSON line: the ms of every timed call (the caller takes their median, by
``hrc.benchmarks.common.percentile``), the providers the session got, the package version.
"""

import json
import sys
import time

import numpy as np
import onnxruntime as ort


def main() -> None:
    model, npz, threads, calls = sys.argv[1], sys.argv[2], int(sys.argv[3]), int(sys.argv[4])
    with np.load(npz) as data:
        feed = {k: data[k] for k in data.files}
    options = ort.SessionOptions()
    options.intra_op_num_threads = threads
    provider_options = {"device_type": "CPU", "num_of_threads": str(threads)}
    session = ort.InferenceSession(
        model,
        options,
        providers=[("OpenVINOExecutionProvider", provider_options), "CPUExecutionProvider"],
    )
    session.run(None, feed)
    times = []
    for _ in range(calls):
        start = time.perf_counter()
        session.run(None, feed)
        times.append(time.perf_counter() - start)
    print(
        json.dumps(
            {
                "call_ms": [t * 1e3 for t in times],
                "providers": session.get_providers(),
                "onnxruntime": ort.__version__,
            }
        )
    )


if __name__ == "__main__":
    main()
