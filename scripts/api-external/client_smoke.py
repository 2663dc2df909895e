"""Uses the client generated from openapi/openapi.json: submit an experiment, wait for it, read its results; the
same for a small paired study (its runs, summary and bands).

Run by scripts/test-api-external.sh with the generated package on PYTHONPATH:
    python client_smoke.py BASE_URL TOKEN
"""

import sys
import time

from foftsim_client import AuthenticatedClient, Client
from foftsim_client.api.experiments import (
    get_experiment,
    get_trajectory,
    list_experiments,
    submit_experiment,
)
from foftsim_client.api.studies import get_study, study_bands, study_runs, study_summary, submit_study
from foftsim_client.models import (
    ControllerSpecFtsmc,
    ControllerSpecFtsmcType,
    ExperimentSpec,
    MetricsSpec,
    SolverSpec,
    Status,
    StudySpec,
    Trajectory,
)


def read_trajectory(client: Client, experiment_id, max_points=None) -> Trajectory:
    """GET the trajectory through the generated `get_trajectory` and its generated `Trajectory` model."""
    kwargs = {} if max_points is None else {"max_points": max_points}
    response = get_trajectory.sync_detailed(client=client, id=experiment_id, **kwargs)
    assert response.status_code == 200, response.status_code
    assert isinstance(response.parsed, Trajectory), type(response.parsed)
    return response.parsed


def main() -> int:
    base, token = sys.argv[1], sys.argv[2]
    client = AuthenticatedClient(base_url=base, token=token, raise_on_unexpected_status=True)
    anonymous = Client(base_url=base, raise_on_unexpected_status=True)

    # Mutating without the token is refused (reads stay open).
    spec = ExperimentSpec(
        name="client smoke",
        controller=ControllerSpecFtsmc(type_=ControllerSpecFtsmcType.FTSMC),
        solver=SolverSpec(duration=1.0),
        metrics=MetricsSpec(transient_time=0.5),
    )
    refused = submit_experiment.sync_detailed(client=anonymous, body=spec)
    assert refused.status_code == 401, refused.status_code

    created = submit_experiment.sync_detailed(client=client, body=spec)
    assert created.status_code == 202, (created.status_code, created.content)
    exp = created.parsed
    assert exp is not None and exp.status in (Status.QUEUED, Status.RUNNING), exp
    assert created.headers["location"] == f"/experiments/{exp.id}"

    deadline = time.monotonic() + 60
    while True:
        exp = get_experiment.sync(client=anonymous, id=exp.id)
        if exp.status not in (Status.QUEUED, Status.RUNNING):
            break
        assert time.monotonic() < deadline, "experiment did not finish within 60 s"
        time.sleep(0.05)
    assert exp.status == Status.SUCCEEDED, exp
    metrics = exp.metrics
    assert metrics is not None and metrics.steps == 1000, metrics
    assert len(metrics.iae) == 2 and all(v >= 0 for v in metrics.iae), metrics.iae
    assert exp.spec.controller.type_ == ControllerSpecFtsmcType.FTSMC

    traj = read_trajectory(anonymous, exp.id)
    assert len(traj.t) == 1001 and len(traj.q) == 2 and len(traj.tau[0]) == 1001
    assert len(traj.disturbance) == 2 and len(traj.disturbance[0]) == 1001
    small = read_trajectory(anonymous, exp.id, max_points=100)
    assert len(small.t) == 100
    assert max(small.tau[0]) == max(traj.tau[0]) and min(small.tau[0]) == min(traj.tau[0])

    page = list_experiments.sync(client=anonymous, status=Status.SUCCEEDED, limit=100)
    assert any(item.id == exp.id for item in page.items)

    study = run_study(client, anonymous)

    print(
        f"client smoke: study {study} succeeded; experiment {exp.id} succeeded; IAE = {metrics.iae}; "
        f"{len(traj.t)} samples, {len(small.t)} after decimation"
    )
    return 0


def run_study(client: AuthenticatedClient, anonymous: Client) -> str:
    """A 2-variant × 3-seed study through the generated study operations; returns its id."""
    spec = StudySpec.from_dict(
        {
            "name": "client smoke study",
            "base": {
                "solver": {"duration": 1.0},
                "metrics": {"transient_time": 0.5},
                "noise": {"position_std": [0.001, 0.001], "velocity_std": [0.01, 0.01], "seed": 1},
            },
            "variants": [
                {"name": "foftntsm", "set": {"/controller": {"type": "foftntsm"}}},
                {"name": "ftsmc", "set": {"/controller": {"type": "ftsmc"}}},
            ],
            "replicates": {"count": 3},
        }
    )
    refused = submit_study.sync_detailed(client=anonymous, body=spec)
    assert refused.status_code == 401, refused.status_code
    created = submit_study.sync_detailed(client=client, body=spec)
    assert created.status_code == 202, (created.status_code, created.content)
    study = created.parsed
    assert study is not None and study.total == 6, study
    assert created.headers["location"] == f"/studies/{study.id}"

    deadline = time.monotonic() + 60
    while study.status.value in ("queued", "running"):
        assert time.monotonic() < deadline, "study did not finish within 60 s"
        time.sleep(0.05)
        study = get_study.sync(client=anonymous, id=study.id)
    assert study.status.value == "succeeded", study
    assert study.counts.succeeded == 6, study.counts

    runs = study_runs.sync(client=anonymous, id=study.id)
    assert len(runs.items) == 6, len(runs.items)
    seeds = {(r.variant, r.seed) for r in runs.items}
    assert seeds == {(v, s) for v in ("foftntsm", "ftsmc") for s in (1, 2, 3)}, seeds  # paired seeds

    summary = study_summary.sync(client=anonymous, id=study.id)
    iae = [m for m in summary.metrics if m.metric == "iae" and m.joint == 1 and m.variant == "ftsmc"]
    assert len(iae) == 1 and iae[0].summary.n == 3, iae
    values = sorted(r.metrics.iae[0] for r in runs.items if r.variant == "ftsmc")
    assert abs(iae[0].summary.median - values[1]) <= 1e-12 * values[1], (iae[0].summary.median, values)
    assert any(c.a == "foftntsm" and c.b == "ftsmc" for c in summary.comparisons)

    bands = study_bands.sync(client=anonymous, id=study.id, variant="ftsmc")
    assert bands.n == 3 and len(bands.joints) == 2 and len(bands.joints[0].p50) == len(bands.t), bands.n
    return str(study.id)


if __name__ == "__main__":
    sys.exit(main())
