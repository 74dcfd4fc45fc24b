"""A generation spread over the devices of a Ray cluster (the `ray` package: an existing engine,
not a scheduler of our own): `jellywarp evolve ... --cluster ADDRESS`.

The creatures of a generation are cut into one sub-batch per device of the cluster (a GPU each
on CUDA, a CPU each on the CPU); each Ray worker runs its sub-batch as one batch on its device
and sends back the eq. 13 terms. A creature's results do not depend on the batch it runs in
(jellywarp.batch), so the evolution is the same as a local one. Every node of the cluster needs
jellywarp installed (README, "Evolution": starting a cluster on several GPU hosts).

``ADDRESS``: ``local:N`` starts a Ray cluster of N workers on this machine; anything else is
handed to ``ray.init(address=...)`` (``auto``, ``HOST:PORT``, ``ray://HOST:PORT``).
"""

import tomllib

import numpy as np

from jellywarp.devices import quiet_warp
from jellywarp.evaluation import summary_terms
from jellywarp.run import run_batch
from jellywarp.scene import check_scene, scene_to_toml
from jellywarp.solvers import SolverUnavailable


def evaluate_sub_batch(scene_texts: list, device: str) -> list:
    """A Ray worker's job: the scenes (TOML text) run as one batch on ``device``."""
    quiet_warp()
    scenes = [check_scene(tomllib.loads(text)) for text in scene_texts]
    summaries, _ = run_batch(scenes, device=device, progress=False)
    return [summary_terms(s) for s in summaries]


class RayEvaluator:
    """Evaluates a generation's scenes on the workers of a Ray cluster."""

    def __init__(self, address: str, device: str):
        try:
            import ray   # optional: the cluster extra
        except ImportError:
            raise SolverUnavailable("--cluster needs the ray package, which is not installed: "
                                    "pip install 'jellywarp[cluster]'") from None
        self.ray, self.device = ray, device
        options = dict(include_dashboard=False, log_to_driver=False, ignore_reinit_error=True)
        if address.startswith("local:"):
            ray.init(num_cpus=int(address.split(":", 1)[1]), **options)
        else:
            ray.init(address=address, **options)
        resources = ray.cluster_resources()
        cuda = device.startswith("cuda")
        self.workers = int(resources.get("GPU" if cuda else "CPU", 0))
        if self.workers < 1:
            raise RuntimeError(f"the Ray cluster at {address} has no {'GPU' if cuda else 'CPU'}"
                               f" to run on (resources: {resources})")
        self.task = ray.remote(num_gpus=1 if cuda else 0, num_cpus=1)(evaluate_sub_batch)
        self.worker_device = "cuda:0" if cuda else "cpu"   # Ray gives each task its own GPU

    def run(self, scenes: list, label: str) -> list[dict]:
        texts = [scene_to_toml(s) for s in scenes]
        parts = [p for p in np.array_split(np.arange(len(texts)), self.workers) if len(p)]
        futures = [self.task.remote([texts[k] for k in p], self.worker_device) for p in parts]
        return [t for result in self.ray.get(futures) for t in result]

    def close(self) -> None:
        self.ray.shutdown()
