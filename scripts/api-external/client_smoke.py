"""Uses the client generated from openapi/openapi.json: submit an experiment, wait for it, read its results; the
same for a small paired study (its runs, summary and bands).

Run by scripts/test-api-external.sh with the generated package on PYTHONPATH:
    python client_smoke.py BASE_URL TOKEN
"""

import io
import sys
import time

from foftsim_client import AuthenticatedClient, Client
from foftsim_client.api.experiments import (
    cancel_experiment,
    delete_experiment,
    get_experiment,
    get_trajectory,
    list_experiments,
    submit_experiment,
)
from foftsim_client.api.models import delete_model, get_model, get_model_urdf, list_models, upload_model
from foftsim_client.api.studies import get_study, study_bands, study_runs, study_summary, submit_study
from foftsim_client.types import File
from foftsim_client.models import (
    ControllerSpecFtsmc,
    ControllerSpecFtsmcType,
    ExperimentSpec,
    JointType,
    ModelUpload,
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
    model = run_models(client, anonymous)
    cancelled = run_cancel(client, anonymous)

    print(
        f"client smoke: model {model} uploaded, read and deleted; study {study} succeeded; {cancelled}; experiment {exp.id} succeeded; IAE = {metrics.iae}; "
        f"{len(traj.t)} samples, {len(small.t)} after decimation"
    )
    return 0


def run_cancel(client: AuthenticatedClient, anonymous: Client) -> str:
    """Cancels a 20 s run at once through the generated `cancel_experiment`: it is `cancelled` and stays so (the
    run, wherever it was, does not overwrite it), then deletes it. A run that finished first is a 409."""
    spec = ExperimentSpec(name="client smoke cancel", solver=SolverSpec(duration=20.0))
    created = submit_experiment.sync_detailed(client=client, body=spec)
    assert created.status_code == 202, (created.status_code, created.content)
    exp_id = created.parsed.id
    assert cancel_experiment.sync_detailed(client=anonymous, id=exp_id).status_code == 401
    answer = cancel_experiment.sync_detailed(client=client, id=exp_id)
    if answer.status_code == 409:
        outcome = "cancel too late (the run had finished)"
        assert get_experiment.sync(client=anonymous, id=exp_id).status == Status.SUCCEEDED
    else:
        assert answer.status_code == 200, (answer.status_code, answer.content)
        assert answer.parsed.status == Status.CANCELLED, answer.parsed
        assert answer.parsed.error.message == "cancelled by request", answer.parsed.error
        time.sleep(1.0)
        again = get_experiment.sync(client=anonymous, id=exp_id)
        assert again.status == Status.CANCELLED and again.metrics is None, again
        outcome = f"experiment {exp_id} cancelled"
        assert cancel_experiment.sync_detailed(client=client, id=exp_id).status_code == 409
    assert delete_experiment.sync_detailed(client=client, id=exp_id).status_code == 204
    assert get_experiment.sync_detailed(client=anonymous, id=exp_id).status_code == 404
    return outcome


TWO_LINK = """<robot name="smoke_arm">
  <link name="base"/>
  <link name="l1"><inertial><mass value="1.5"/><inertia ixx="0.02" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.001"/></inertial></link>
  <link name="l2"><inertial><mass value="0.5"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.001"/></inertial></link>
  <joint name="shoulder" type="revolute"><parent link="base"/><child link="l1"/><axis xyz="0 1 0"/>
    <limit lower="-1.5" upper="1.5" effort="40" velocity="3"/></joint>
  <joint name="elbow" type="continuous"><parent link="l1"/><child link="l2"/><origin xyz="0 0 0.4"/><axis xyz="0 1 0"/></joint>
</robot>
"""


def run_models(client: AuthenticatedClient, anonymous: Client) -> str:
    """Upload a URDF through the generated `upload_model` and its `ModelUpload`/`Model` types, read it back in the
    list, by id and as text, then delete it; returns its id."""
    refused = upload_model.sync_detailed(client=anonymous, body=ModelUpload(urdf=TWO_LINK, name="smoke"))
    assert refused.status_code == 401, refused.status_code
    created = upload_model.sync_detailed(client=client, body=ModelUpload(urdf=TWO_LINK, name="smoke"))
    assert created.status_code == 201, (created.status_code, created.content)
    model = created.parsed
    assert created.headers["location"] == f"/models/{model.id}"
    assert [j.name for j in model.summary.joints] == ["shoulder", "elbow"], model.summary
    assert model.summary.joints[0].type_ == JointType.REVOLUTE and model.summary.joints[0].effort == 40.0
    assert model.summary.joints[1].type_ == JointType.CONTINUOUS and model.summary.joints[1].lower is None
    assert abs(model.summary.total_mass - 2.0) < 1e-12 and model.summary.link_count == 3
    again = upload_model.sync_detailed(client=client, body=ModelUpload(urdf=TWO_LINK, name="smoke"))
    assert again.status_code == 200 and again.parsed.id == model.id, again.status_code

    page = list_models.sync(client=anonymous, limit=100)
    ids = [m.id for m in page.items]
    assert ids[:4] == ["double_pendulum", "ur5", "panda", "paper_arm"] and model.id in ids, ids
    assert get_model.sync(client=anonymous, id="ur5").summary.joints[0].name == "shoulder_pan_joint"
    assert get_model.sync(client=anonymous, id=model.id).name == "smoke"
    text = get_model_urdf.sync_detailed(client=anonymous, id=model.id)
    assert text.status_code == 200 and text.content.decode() == TWO_LINK

    # The XML form: the URDF as the body; named by its <robot name>.
    xml = upload_model.sync_detailed(client=client, body=File(payload=io.BytesIO(TWO_LINK.encode())))
    assert xml.status_code == 201, (xml.status_code, xml.content)
    assert xml.parsed.name == "smoke_arm" and xml.parsed.id != model.id and xml.parsed.sha256 == model.sha256
    assert delete_model.sync_detailed(client=client, id=xml.parsed.id).status_code == 204

    builtin = delete_model.sync_detailed(client=client, id="ur5")
    assert builtin.status_code == 409, builtin.status_code
    deleted = delete_model.sync_detailed(client=client, id=model.id)
    assert deleted.status_code == 204, deleted.status_code
    gone = get_model.sync_detailed(client=anonymous, id=model.id)
    assert gone.status_code == 404, gone.status_code
    return model.id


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
