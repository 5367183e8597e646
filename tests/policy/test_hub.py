"""The Hub round trip, with the real ``huggingface_hub`` client against a Hub-compatible
server on loopback (``tests/hub_server.py``): lerobot-train pushes the policy, its config,
processors and a model card; ``from_pretrained`` and lerobot-eval pull them back by repo id.

Every client runs with ``HF_ENDPOINT`` on 127.0.0.1 and a dead proxy for everything else,
so no test reaches the internet.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from hub_server import TOKEN, hub_env, module_hub_env  # noqa: F401  (fixtures)

from lerobot_pointflowmatch import compat
from lerobot_pointflowmatch.cli import console_script

REPO_ID = "testuser/pfm-tiny"
N_POINTS = 64
TASK = "close_door"
REPO = Path(__file__).resolve().parents[2]


# --------------------------------------------------------------------------- fast
def test_loopback_hub_basics(hub_env, tmp_path):  # noqa: F811
    from huggingface_hub import HfApi, hf_hub_download, snapshot_download
    from huggingface_hub.utils import EntryNotFoundError, RepositoryNotFoundError

    api = HfApi(endpoint=hub_env.url, token=TOKEN)
    folder = tmp_path / "folder"
    (folder / "sub").mkdir(parents=True)
    (folder / "config.json").write_text('{"a": 1}')
    (folder / "sub" / "weights.bin").write_bytes(bytes(range(256)) * 64)
    (folder / "README.md").write_text("---\nlicense: apache-2.0\ntags: [robotics]\n---\n\n# card\n")

    url = api.create_repo("testuser/basics", exist_ok=True)
    assert url.repo_id == "testuser/basics" and url.endpoint == hub_env.url
    assert api.create_repo("testuser/basics", exist_ok=True).repo_id == "testuser/basics"
    info = api.upload_folder(repo_id="testuser/basics", folder_path=folder, commit_message="first")
    assert info.oid == api.model_info("testuser/basics").sha
    assert hub_env.uploaded("testuser/basics") == [["README.md", "config.json", "sub/weights.bin"]]
    assert sorted(api.list_repo_files("testuser/basics")) == ["README.md", "config.json", "sub/weights.bin"]
    assert api.file_exists("testuser/basics", "sub/weights.bin")
    assert not api.file_exists("testuser/basics", "nope.bin")

    # Pushing the same folder again uploads nothing (the server reports the files' oids).
    api.upload_folder(repo_id="testuser/basics", folder_path=folder)
    assert len(hub_env.uploaded("testuser/basics")) == 1

    cache = tmp_path / "cache"
    path = hf_hub_download("testuser/basics", "sub/weights.bin", cache_dir=cache, endpoint=hub_env.url)
    assert Path(path).read_bytes() == (folder / "sub" / "weights.bin").read_bytes()
    snapshot = snapshot_download("testuser/basics", cache_dir=tmp_path / "cache2", endpoint=hub_env.url)
    assert (Path(snapshot) / "config.json").read_text() == '{"a": 1}'

    with pytest.raises(EntryNotFoundError):
        hf_hub_download("testuser/basics", "missing.json", cache_dir=cache, endpoint=hub_env.url)
    with pytest.raises(RepositoryNotFoundError):
        hf_hub_download("testuser/no-such-repo", "config.json", cache_dir=cache, endpoint=hub_env.url)
    with pytest.raises(RepositoryNotFoundError):
        api.model_info("testuser/no-such-repo")

    # Writing needs a token, like on the Hub.
    with pytest.raises(Exception, match="401"):
        HfApi(endpoint=hub_env.url, token=False).create_repo("testuser/anonymous")


def test_loopback_hub_answers_unknown_requests_with_501(tmp_path):
    import requests
    from hub_server import HubServer

    with HubServer(tmp_path) as server:
        response = requests.get(f"{server.url}/api/models/testuser/x/discussions", proxies={})
    assert response.status_code == 501 and "does not implement GET" in response.json()["error"]
    assert server.unknown == ["GET /api/models/testuser/x/discussions"]


# --------------------------------------------------------------------------- slow, end to end
def run(args: list[str], cwd: Path, **env: str) -> subprocess.CompletedProcess:
    """A CLI or script with this process's environment (the loopback Hub's) and ``env``."""
    full_env = os.environ | {"WANDB_MODE": "disabled", "OMP_NUM_THREADS": "1"} | env
    result = subprocess.run(args, cwd=cwd, env=full_env, capture_output=True, text=True)
    assert result.returncode == 0, f"{args[0]} failed:\n{result.stdout[-3000:]}\n{result.stderr[-6000:]}"
    return result


@pytest.fixture(scope="module")
def pushed(module_hub_env, tmp_path_factory):  # noqa: F811
    """lerobot-train on the synthetic task, pushing to ``REPO_ID`` on the loopback Hub."""
    from lerobot_pointflowmatch.data.synthetic import write_synthetic_dataset

    work = tmp_path_factory.mktemp("push")
    data = work / "reach"
    write_synthetic_dataset(data, num_episodes=4, n_points=N_POINTS, seed=0)
    out = work / "train"
    run(
        [console_script("lerobot-train"),
         "--policy.type=pointflowmatch", "--dataset.repo_id=local/pfm_synthetic_reach",
         f"--dataset.root={data}",
         "--policy.device=cpu", "--policy.horizon=8", "--policy.down_dims=[32,64,128]",
         "--policy.push_to_hub=true", f"--policy.repo_id={REPO_ID}",
         "--steps=10", "--batch_size=4", "--save_freq=10", "--num_workers=0", *compat.train_cli_flags(),
         f"--output_dir={out}"],
        work,
    )  # fmt: skip
    return module_hub_env, out / "checkpoints" / "last" / "pretrained_model"


@pytest.mark.slow
def test_lerobot_train_pushes_model_config_processors_and_card(pushed):
    hub, checkpoint = pushed
    # Three commits: the policy (push_model_to_hub), then each processor (HubMixin.push_to_hub).
    local = sorted(p.name for p in checkpoint.iterdir())
    pre = [name for name in local if name.startswith("policy_preprocessor")]
    post = [name for name in local if name.startswith("policy_postprocessor")]
    assert "policy_preprocessor.json" in pre and "policy_postprocessor.json" in post
    assert any(name.endswith("normalizer_processor.safetensors") for name in pre)  # the statistics
    assert any(name.endswith("unnormalizer_processor.safetensors") for name in post)
    # LeRobot 0.4.4 and 0.6 push the card and train config with the weights, 0.7 in a commit of
    # its own after the processors; each processor is always a commit of its own.
    uploads = hub.uploaded(REPO_ID)
    assert pre in uploads and post in uploads
    assert sorted(name for commit in uploads for name in commit) == sorted(
        ["README.md", "config.json", "model.safetensors", "train_config.json", *pre, *post]
    )
    files = hub.files(REPO_ID)
    # What went up is the last checkpoint plus the model card, the same bytes.
    assert set(files) == set(local) | {"README.md"}
    for name in set(local) - {"train_config.json"}:
        assert files[name] == (checkpoint / name).read_bytes(), name
    config = json.loads(files["config.json"])
    assert config["type"] == "pointflowmatch" and config["repo_id"] == REPO_ID and config["horizon"] == 8
    assert json.loads(files["train_config.json"])["dataset"]["repo_id"] == "local/pfm_synthetic_reach"

    from huggingface_hub import ModelCard

    card = ModelCard(files["README.md"].decode())
    assert card.data.library_name == "lerobot" and card.data.pipeline_tag == "robotics"
    datasets = card.data.datasets  # a list in our card, a string in LeRobot 0.7's
    assert (datasets if isinstance(datasets, list) else [datasets]) == ["local/pfm_synthetic_reach"]
    assert {"pointflowmatch", "lerobot", "robotics"} <= set(card.data.tags)
    assert card.data.model_name == "pointflowmatch" and f"--policy.path={REPO_ID}" in card.text
    assert "observation.pointcloud" in card.text  # the inputs (our card on 0.4.4/0.6, LeRobot's on 0.7)
    assert "not recognized" not in card.text  # LeRobot's template text for unknown policy types


ACT = """
import sys
import torch
from lerobot.policies.factory import make_pre_post_processors
from lerobot_pointflowmatch import PointFlowMatchPolicy
from lerobot_pointflowmatch.data.synthetic import synthetic_episode

path, out = sys.argv[1:]
policy = PointFlowMatchPolicy.from_pretrained(path).eval()
pre, post = make_pre_post_processors(policy.config, pretrained_path=path)
episode = synthetic_episode(seed=123, n_points=%d)
torch.manual_seed(5)
actions = []
for t in range(%d):  # more frames than one chunk's executed actions: several inferences
    obs = {k: torch.as_tensor(episode[k][t]) for k in ("observation.state", "observation.pointcloud")}
    actions.append(post(policy.select_action(pre(obs))))
torch.save(torch.stack(actions), out)
"""


@pytest.mark.slow
def test_from_pretrained_pulls_a_policy_that_acts_identically(pushed, tmp_path):
    hub, checkpoint = pushed
    script = ACT % (N_POINTS, 4)
    # Each load in a fresh process; the Hub one with an empty cache of its own.
    run([sys.executable, "-c", script, str(checkpoint), str(tmp_path / "local.pt")], tmp_path)
    before = len(hub.requests)
    cache = tmp_path / "hf_home"
    run(
        [sys.executable, "-c", script, REPO_ID, str(tmp_path / "hub.pt")],
        tmp_path,
        HF_HOME=str(cache),
        HF_HUB_CACHE=str(cache / "hub"),
    )
    # Every file but the card and the train config was resolved (HEAD, then GET unless a blob
    # with the same ETag was already fetched: the normalizer and unnormalizer states hold the
    # same statistics, so they are the same blob).
    resolved = {p.rsplit("/", 1)[-1] for _, p in hub.requests[before:] if "/resolve/" in p}
    assert resolved == set(hub.files(REPO_ID)) - {"README.md", "train_config.json"}
    snapshot = next((cache / "hub" / "models--testuser--pfm-tiny" / "snapshots").iterdir())
    assert (snapshot / "model.safetensors").read_bytes() == (checkpoint / "model.safetensors").read_bytes()

    import torch

    local, pulled = torch.load(tmp_path / "local.pt"), torch.load(tmp_path / "hub.pt")
    assert local.shape == (4, 1, 10) and bool(torch.isfinite(local).all())
    torch.testing.assert_close(pulled, local, atol=0, rtol=0)


@pytest.mark.slow
def test_lerobot_eval_runs_from_the_hub_id(pushed, tmp_path):
    hub, _ = pushed
    cache = tmp_path / "hf_home"
    out = tmp_path / "eval"
    assert not (tmp_path / REPO_ID).exists()  # the id is no local path
    before = len(hub.requests)
    run(
        [console_script("lerobot-eval"), f"--policy.path={REPO_ID}", "--env.type=panda_pointcloud",
         f"--env.task={TASK}", f"--env.cloud.num_points={N_POINTS}", "--env.cloud.cameras=[front]",
         "--env.episode_length=5", "--eval.n_episodes=1", "--eval.batch_size=1", "--policy.device=cpu",
         f"--output_dir={out}"],
        tmp_path,
        HF_HOME=str(cache),
        HF_HUB_CACHE=str(cache / "hub"),
    )  # fmt: skip
    result = json.loads((out / "eval_info.json").read_text())
    assert result["overall"]["n_episodes"] == 1 and len(result["per_task"][0]["metrics"]["successes"]) == 1
    # The policy, its config and both processors came from the Hub, into the empty cache.
    resolved = {p.rsplit("/", 1)[-1] for _, p in hub.requests[before:] if "/resolve/" in p}
    assert {
        "config.json",
        "model.safetensors",
        "policy_preprocessor.json",
        "policy_postprocessor.json",
    } <= resolved
    assert (cache / "hub" / "models--testuser--pfm-tiny" / "snapshots").is_dir()


@pytest.mark.slow
def test_example_06_pushes_a_checkpoint_and_loads_it_back(pushed, tmp_path):
    hub, checkpoint = pushed
    repo_id = "testuser/pfm-uploaded"
    bin_dir = str(Path(sys.executable).parent)  # hf, python and lerobot-eval of this venv
    result = run(
        ["bash", str(REPO / "examples" / "06_hub.sh"), repo_id, str(checkpoint),
         "--env.cloud.cameras=[front]", "--env.episode_length=3"],
        tmp_path,
        PATH=bin_dir + os.pathsep + os.environ["PATH"], TASK=TASK, POINTS=str(N_POINTS), EPISODES="1",
    )  # fmt: skip
    assert hub.uploaded(repo_id) == [sorted(p.name for p in checkpoint.iterdir())]
    assert f"{repo_id}: pointflowmatch" in result.stdout and "action (1, 10)" in result.stdout
    assert (tmp_path / "outputs" / "eval" / "hub_testuser_pfm-uploaded" / "eval_info.json").exists()
