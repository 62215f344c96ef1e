"""The README's newcomer commands and Python snippets run as the README and its pages write them.

The commands (``.venv/bin/python -m iscm_torchrl.demo ...`` / ``.listen ...``, in bash blocks and
inline code) and the ``python`` blocks of "TorchRL env" and "Sound" are read from README.md and the
docs pages it links (``tests/docs_text.py``), so the tests follow their text. Each runs in a
subprocess with the repo's virtualenv, from a scratch directory; the tests check the exit code, the
files promised and the shapes claimed.
"""

from __future__ import annotations

import json
import re
import shlex
import subprocess
import sys
import wave
from pathlib import Path

import pytest
from omegaconf import OmegaConf

from tests.docs_text import PAGES, README, REPO, TEXT

VENV_PYTHON = REPO / ".venv" / "bin" / "python"
PY = str(VENV_PYTHON) if VENV_PYTHON.exists() else sys.executable
PREFIX = ".venv/bin/python -m iscm_torchrl."
TIMEOUT = 600


def readme_commands(module: str) -> list[tuple[str, list[str]]]:
    """Every README command ``.venv/bin/python -m iscm_torchrl.<module> ...``, with the files its
    trailing comment names: lines of bash blocks (``\\`` continuations joined) and inline code."""
    found = []
    for block in re.findall(r"^```bash\n(.*?)^```", TEXT, re.S | re.M):
        for line in block.replace("\\\n", " ").splitlines():
            command, _, comment = line.partition("#")
            found.append((command, re.findall(r"[\w.-]+\.(?:png|wav|mp4)\b", comment)))
    prose = re.sub(r"^```.*?^```", "", TEXT, flags=re.S | re.M)
    found += [(span, []) for span in re.findall(r"`([^`]+)`", prose)]
    out = []
    for command, files in found:
        command = " ".join(command.split())
        if command == PREFIX + module or command.startswith(PREFIX + module + " "):
            out.append((command, files))
    return out


def python_block(heading: str) -> str:
    """The one ``python`` block of the section ``heading`` of the README or its pages (up to the next heading)."""
    start = TEXT.index(heading + "\n")
    following = re.search(r"^#{1,6} ", TEXT[start + len(heading):], re.M)
    section = TEXT[start:start + len(heading) + (following.start() if following else len(TEXT))]
    blocks = re.findall(r"^```python\n(.*?)^```", section, re.S | re.M)
    assert len(blocks) == 1, f"{heading}: {len(blocks)} python blocks"
    return blocks[0]


def run_command(command: str, cwd: Path) -> subprocess.CompletedProcess:
    args = shlex.split(command)
    assert args[0] == ".venv/bin/python"
    r = subprocess.run([PY, *args[1:]], cwd=cwd, capture_output=True, text=True, timeout=TIMEOUT)
    assert r.returncode == 0, f"{command}\n{r.stdout[-2000:]}\n{r.stderr[-3000:]}"
    return r


def run_python(code: str, cwd: Path) -> dict:
    """Run ``code`` in a fresh interpreter; it prints one line ``RESULT <json>``, returned."""
    r = subprocess.run([PY, "-c", code], cwd=cwd, capture_output=True, text=True, timeout=TIMEOUT)
    assert r.returncode == 0, f"{r.stdout[-2000:]}\n{r.stderr[-3000:]}"
    lines = [line for line in r.stdout.splitlines() if line.startswith("RESULT ")]
    assert len(lines) == 1, r.stdout[-2000:]
    return json.loads(lines[0][len("RESULT "):])


def overrides(command: str) -> dict[str, str]:
    return dict(arg.split("=", 1) for arg in shlex.split(command)[3:] if "=" in arg and not arg.startswith("-"))


DEMO = readme_commands("demo")
LISTEN = readme_commands("listen")


def test_readme_has_the_newcomer_commands():
    assert DEMO and LISTEN
    assert any(command == PREFIX + "demo task=push_out_three" for command, _ in DEMO)


@pytest.mark.parametrize("command, promised", DEMO, ids=[c for c, _ in DEMO])
def test_demo_command(command, promised, tmp_path):
    import imageio.v2 as imageio

    r = run_command(command, tmp_path)
    assert re.search(r"^success: (True|False) after \d+ steps", r.stdout, re.M), r.stdout[-2000:]
    png = overrides(command).get("frames_png", OmegaConf.load(REPO / "iscm_torchrl/configs/demo.yaml").frames_png)
    assert png == "demo_frames.png" and f"`{png}`" in README  # the file the README promises
    assert set(promised) <= {png}
    strip = imageio.imread(tmp_path / png)
    # The newest RGB frame of each step's stack, 84x84, every second step, side by side.
    assert strip.ndim == 3 and strip.shape[0] == 84 and strip.shape[2] == 3
    assert strip.shape[1] % 84 == 0 and strip.shape[1] // 84 >= 2
    assert strip.std() > 10  # a picture, not a blank


@pytest.mark.parametrize("command, promised", LISTEN, ids=[c for c, _ in LISTEN])
def test_listen_command(command, promised, tmp_path):
    import imageio.v2 as imageio

    r = run_command(command, tmp_path)
    out = overrides(command).get("out", OmegaConf.load(REPO / "iscm_torchrl/configs/listen.yaml").out)
    assert set(promised) == {f"{out}.wav", f"{out}.png"}
    steps = int(re.search(r": (\d+) steps, \d+ with sound", r.stdout).group(1))
    with wave.open(str(tmp_path / f"{out}.wav")) as f:
        assert (f.getnchannels(), f.getsampwidth(), f.getframerate()) == (1, 2, 16000)
        assert f.getnframes() == steps * 800  # 50 ms of audio a control step
    image = imageio.imread(tmp_path / f"{out}.png")
    assert image.shape == (2 * 84, steps * 84, 3)  # frames over spectrograms


def test_torchrl_env_snippet(tmp_path):
    snippet = python_block("## TorchRL env")
    claim = re.search(r"pixels \[([\d, ]+)\] (\w+)", snippet)
    shape, dtype = [int(x) for x in claim.group(1).split(",")], claim.group(2)
    # The stock-task calls the snippet's comments offer, e.g. make_env("PushCube-v1", sound=False).
    alternatives = [m for line in snippet.splitlines() if "#" in line
                    for m in re.findall(r"make_env\([^)]*\)", line.partition("#")[2])]
    assert alternatives
    checks = f"""
import json
nxt = td["next"]
out = dict(pixels=list(nxt["pixels"].shape), root_pixels=list(td["pixels"].shape), dtype=str(nxt["pixels"].dtype),
           terminated=bool(nxt["terminated"].any()), keys=sorted(k for k in nxt.keys() if isinstance(k, str)),
           alternatives=[])
for call in {alternatives!r}:
    alt = eval(call)
    out["alternatives"].append(list(alt.reset()["pixels"].shape))
    alt.close()
print("RESULT " + json.dumps(out))
"""
    result = run_python(snippet + checks, tmp_path)
    steps = shape[1]
    if result["terminated"]:  # random actions cleared the circle early: the rollout stops there
        assert result["pixels"][1] <= steps
        shape[1] = result["pixels"][1]
    assert result["pixels"] == shape and result["root_pixels"] == shape
    assert result["dtype"] == f"torch.{dtype}"
    assert {"impact_impulse", "reward", "done", "audio", "spectrogram", "sound_event"} <= set(result["keys"])
    assert result["alternatives"] == [[1, 9, 84, 84]] * len(alternatives)


def test_stock_task_sound_snippet(tmp_path):
    snippet = python_block("# Sound")
    assert 'attach_contact_impulses(env, [env.unwrapped.obj], ["wood"])' in snippet
    checks = """
import json
from iscm_torchrl.materials import material_id
td = env.rollout(5)["next"]
shapes = {k: list(td[k].shape)
          for k in ("pixels", "impact_impulse", "material_id", "audio", "spectrogram", "sound_event")}
print("RESULT " + json.dumps(dict(shapes=shapes, wood=bool((td["material_id"] == material_id("wood")).all()))))
"""
    result = run_python(snippet + checks, tmp_path)
    t = result["shapes"]["pixels"][1]
    assert 1 <= t <= 5
    assert result["shapes"] == {"pixels": [1, t, 3, 84, 84], "impact_impulse": [1, t, 1, 5], "material_id": [1, t, 1],
                                "audio": [1, t, 800], "spectrogram": [1, t, 1, 32, 32], "sound_event": [1, t, 1]}
    assert result["wood"]


def test_the_readme_lint_command_is_ci_s_and_the_code_passes_it():
    """The README's contributing command is the one ``.ci/run`` runs, and the tree is clean under it."""
    commands = [" ".join(line.partition("#")[0].split())
                for block in re.findall(r"^```bash\n(.*?)^```", TEXT, re.S | re.M) for line in block.splitlines()]
    lint = [c for c in commands if c.startswith(".venv/bin/ruff")]
    assert lint == [".venv/bin/ruff check ."], lint
    assert lint[0] in (REPO / ".ci" / "run").read_text()
    ruff = Path(PY).with_name("ruff")
    r = subprocess.run([str(ruff), *shlex.split(lint[0])[1:]], cwd=REPO, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stdout[-3000:]


def test_the_readme_links_each_of_its_pages():
    """The pages whose commands these tests run are the README's reference: it links every one."""
    assert all(f"]({page})" in README for page in PAGES)
    assert all((REPO / page).read_text().startswith("# ") for page in PAGES)
