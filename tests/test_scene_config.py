"""The scene file's one strict reader (`strict_config`, `sim.TaskConfig`, `pour.scene`): every leaf of the shipped
YAML given a wrong type, a negative or an inverted range, left out, or joined by a misspelt key is one line naming
the file and the key path, within a time limit; `--config` / `--set` on the commands that build a scene (exit 2
before any work); the effective configuration in the evaluation's run identity."""

from __future__ import annotations

import copy
import fnmatch
import json
import signal
from contextlib import contextmanager
from dataclasses import replace
from pathlib import Path

import pytest
import yaml

from pour.put_away.config import PutAwayConfig
from pour.scene import load_control_params, load_geometry_params, load_scene, scene_of
from scenes import DEFAULT_TASK_CONFIG
from sim import SceneConfigError, TaskConfig
from sim.config import SIM_SECTION_TYPES
from sim.families import parse_class
from strict_config import ConfigError, ConfigSource, apply_overrides, from_mapping

RAW = yaml.safe_load(DEFAULT_TASK_CONFIG.read_text())
FILE = Path("mutated.yaml")
SHIPPED = TaskConfig.load()

# Leaves that are coordinates, joint angles or directions: any sign is meaningful.
SIGNED = ("robot.base_position", "robot.home_qpos", "workspace.surface_height", "workspace.x_range",
          "workspace.y_range", "camera.position", "camera.look_at", "camera.wrist_camera_position",
          "camera.wrist_camera_xyaxes", "task.object_yaw", "sequencer.approach.ready_q",
          "sequencer.approach.pitches", "sequencer.approach.yaws", "sequencer.pour.yaws", "ik.environment_box",
          "objects.*.handle_angle", "put_away.motion.place_yaws", "put_away.motion.ready_q",
          "put_away.motion.via_q")
# Pairs of numbers that are not [low, high] ranges.
NOT_RANGES = ("liquid.solref", "put_away.motion.via_heights")
# Keys a block may leave out (the class's shared look, a vessel without a handle, a family's own mass).
OPTIONAL = ("objects.*.class", "objects.*.band_probability", "objects.*.handle_color_value", "objects.*.color_hue",
            "objects.*.color_saturation", "objects.*.families.*.mass")
# Mappings whose keys are names, not parameters: an extra entry there is a new part, family or class.
FREE_KEYS = ("objects", "objects.*.families")
_DELETE = object()


def _name(path: tuple) -> str:
    out = ""
    for part in path:
        out += f"[{part}]" if isinstance(part, int) else (f".{part}" if out else str(part))
    return out


def _matches(path: tuple, patterns: tuple[str, ...]) -> bool:
    name = _name(tuple(p for p in path if not isinstance(p, int)))
    return any(fnmatch.fnmatchcase(name, pattern) for pattern in patterns)


def _leaves(node, path=()):
    """(path, value) of every scalar and every list (a list's elements too, for the type mutation)."""
    if isinstance(node, dict):
        for key, value in node.items():
            yield from _leaves(value, (*path, key))
    else:
        yield path, node
        if isinstance(node, list):
            for i, value in enumerate(node):
                yield from _leaves(value, (*path, i))


def _mappings(node, path=()):
    if isinstance(node, dict):
        yield path, node
        for key, value in node.items():
            yield from _mappings(value, (*path, key))


def _set(raw: dict, path: tuple, value) -> dict:
    """A copy of `raw` with the leaf at `path` replaced (or deleted); only the containers on the path are copied."""
    out = copy.copy(raw)
    node = out
    for part in path[:-1]:
        node[part] = copy.copy(node[part])
        node = node[part]
    if value is _DELETE:
        del node[path[-1]]
    else:
        node[path[-1]] = value
    return out


def _numbers(value) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) or (
        isinstance(value, list) and bool(value) and all(_numbers(v) for v in value))


def _negated(value):
    return [_negated(v) for v in value] if isinstance(value, list) else -value


def _negative_somewhere(value) -> bool:
    return any(_negative_somewhere(v) for v in value) if isinstance(value, list) else value < 0


def _cases():
    """(kind, path, mutated value) for every leaf and mapping of the shipped file."""
    for path, value in _leaves(RAW):
        in_list = any(isinstance(p, int) for p in path)
        if isinstance(value, str):
            yield "type", path, 7
        elif isinstance(value, bool) or _numbers(value) and not isinstance(value, list):
            yield "type", path, "wrong"
        elif isinstance(value, list) and not in_list:
            yield "type", path, "wrong"
        if in_list:
            continue
        if _numbers(value) and not _matches(path, SIGNED) and _negative_somewhere(_negated(value)):
            yield "negative", path, _negated(value)
        if (isinstance(value, list) and len(value) == 2 and not _matches(path, NOT_RANGES)
                and (_numbers(value) and value[0] < value[1]
                     or all(isinstance(v, list) for v in value) and value[0] != value[1])):
            yield "inverted", path, [value[1], value[0]]
        if not _matches(path, OPTIONAL):
            yield "missing", path, _DELETE
    for path, _ in _mappings(RAW):
        if not _matches(path, FREE_KEYS):
            yield "unknown", (*path, "body_heigth"), 0.1


CASES = list(_cases())
KINDS = ("type", "negative", "inverted", "missing", "unknown")


@contextmanager
def time_limit(seconds: float):
    """Fail (instead of hanging) when the block runs longer than `seconds`."""
    def _raise(*_):
        raise TimeoutError(f"took more than {seconds} s")

    previous = signal.signal(signal.SIGALRM, _raise)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)


def _read_whole(raw: dict) -> None:
    """The reader every command runs: the whole file, every layer's sections."""
    scene_of(TaskConfig.from_source(ConfigSource(FILE, (), raw, "")))


def _read_section(raw: dict, path: tuple) -> None:
    """The same reader's part for the section `path` lies in, the other sections taken as shipped (a whole read
    costs ~15 ms; thousands of cases must stay fast)."""
    section = path[0]
    base = replace(SHIPPED, source_path=FILE, source=ConfigSource(FILE, (), RAW, ""))
    if section not in RAW:  # a new top-level key: the whole file's check of its sections
        _read_whole(raw)
    elif section in SIM_SECTION_TYPES:
        try:
            from_mapping(SIM_SECTION_TYPES[section], raw.get(section), section)
        except ConfigError as err:
            raise SceneConfigError(str(err.in_file(FILE))) from None
    elif section == "objects":
        parse_class(path[1], raw["objects"].get(path[1]), FILE, SHIPPED.robot.finger_open_width)
    elif section == "geometry":
        load_control_params(replace(base, geometry=raw.get("geometry")))  # the sequencer reads a margin of it
    elif section == "put_away":
        PutAwayConfig.from_task_config(replace(base, put_away=raw.get("put_away")))
    else:
        load_control_params(replace(base, control={**base.control, section: raw.get(section)}))


def _group(path: tuple) -> str:
    return f"objects.{path[1]}" if path[0] == "objects" and len(path) > 1 else str(path[0])


def _message(raw: dict, path: tuple, read=_read_section) -> str:
    with time_limit(2.0):
        try:
            read(raw, path)
        except SceneConfigError as err:
            return str(err)
    return ""


def _names_the_key(message: str, path: tuple) -> bool:
    named = _name(path)
    parent = _name(tuple(p for p in path if not isinstance(p, int)))
    return "\n" not in message and message.startswith(f"{FILE}: ") and (named in message or parent in message)


def test_the_shipped_scene_reads_whole_with_its_angles_in_radians_and_the_mutations_cover_every_kind():
    scene = load_scene()
    seq = scene.control.sequencer
    assert seq.pour.angle == 2.443460952792061 and seq.approach.yaws == (0.0, 0.5, -0.5, 0.8, -0.8)
    assert seq.approach.pitches == (0.0, 0.3490658503988659, 0.6108652381980153)  # 0, 20, 35 degrees
    assert scene.geometry.finger_pad_half_height == seq.grasp.pad_half_height == RAW["robot"]["finger_pad_half_height"]
    assert seq.grasp.top_margin == scene.geometry.grasp_top_margin == RAW["geometry"]["grasp_top_margin"]
    assert scene.franka.pad_centre_depth == scene.config.robot.pad_centre_depth
    assert {kind for kind, _, _ in CASES} == set(KINDS) and len(CASES) > 2000
    groups = {*RAW.keys() - {"objects"}, *(f"objects.{c}" for c in RAW["objects"])}
    assert {_group(path) for _, path, _ in CASES} >= groups


@pytest.mark.parametrize("kind", KINDS)
def test_every_bad_leaf_is_one_line_naming_the_file_and_the_key(kind):
    bad = []
    for k, path, value in CASES:
        if k != kind:
            continue
        message = _message(_set(RAW, path, value), path)
        if not message:
            bad.append(f"{_name(path)} = {value!r} was accepted")
        elif not _names_the_key(message, path):
            bad.append(f"{_name(path)}: {message}")
    assert not bad, f"{len(bad)} cases: " + "; ".join(bad[:8])


def test_the_section_reader_is_the_whole_files_on_a_sample_of_every_group_and_kind():
    sample = {}
    for kind, path, value in CASES:
        sample.setdefault((kind, _group(path)), (path, value))
    for (kind, _), (path, value) in sample.items():
        raw = _set(RAW, path, value)
        whole = _message(raw, path, lambda r, _: _read_whole(r))
        assert whole == _message(raw, path), (kind, _name(path))
    assert len(sample) > 60


def test_an_empty_file_a_syntax_error_a_missing_or_unknown_section_are_one_line(tmp_path):
    path = tmp_path / "scene.yaml"
    for text, expected in (("", r"scene\.yaml: is empty; write the scene's sections"),
                           ("liquid: [1, 2\n", r"scene\.yaml: is not valid YAML at line 2"),
                           ("- 1\n", r"scene\.yaml: holds \[1\], not a mapping"),
                           (yaml.safe_dump({k: v for k, v in RAW.items() if k != "camera"}),
                            r"scene\.yaml: camera is missing; add the section"),
                           (yaml.safe_dump({**RAW, "camrea": {}}),
                            r"scene\.yaml: camrea is not a known section; did you mean 'camera'\?")):
        path.write_text(text)
        with time_limit(5.0), pytest.raises(SceneConfigError, match=expected):
            load_scene(path)
    with pytest.raises(SceneConfigError, match=r"missing\.yaml: does not exist"):
        load_scene(tmp_path / "missing.yaml")


def test_a_class_without_a_novel_family_and_an_unknown_shape_split_class_or_target_are_named():
    for path, value, expected in (
            (("objects", "bottle", "families", "flask", "split"), "train",
             r"objects\.bottle\.families has no family with split 'novel'"),
            (("objects", "cup", "families", "mug", "shape"), "teapot", r"families\.mug\.shape is 'teapot'; choose"),
            (("objects", "cup", "families", "mug", "split"), "test", r"families\.mug\.split is 'test'; choose"),
            (("task", "targets"), ["bowl", "kettle"], r"task\.targets names object 'kettle'"),
            (("put_away", "tools"), ["knife", "fork"], r"put_away\.tools names object 'fork'"),
            (("objects", "pan", "class"), "wok", r"objects\.pan\.class is 'wok'"),
            (("objects", "bottle", "affordances"), {"bdy": "w-grasp", "shoulder": "w-grasp", "neck": "contain",
                                                    "bottom": "w-grasp"},
             r"objects\.bottle\.affordances\.bdy is not a part of a bottle; did you mean 'body'\?"),
            (("objects", "bottle", "families", "wine", "body_heigth"), 0.1,
             r"families\.wine\.body_heigth is not a known object parameter; did you mean 'body_height'\?"),
            (("sequencer", "grasp", "top_clearance"), 0.02,
             r"sequencer\.grasp\.top_clearance is not a known key"),
            (("sequencer", "pour", "angle"), 2.44,  # radians where the key takes degrees
             r"sequencer\.pour\.angle is 2\.44; write a number in \[90, 180\] \(degrees\)"),
            (("geometry", "finger_pad_half_height"), 0.01, r"is set elsewhere; remove it here: it is read from "
                                                           r"robot\.finger_pad_half_height")):
        with pytest.raises(SceneConfigError, match=expected):
            _read_whole(_set(RAW, path, value))


def test_a_negative_particle_radius_that_skips_the_reader_is_refused_not_a_hang():
    from sim import KitchenSim

    for radius, gap in ((-0.005, 0.0006), (0.0, 0.0), (0.005, -0.0106)):
        bad = replace(SHIPPED, liquid=replace(SHIPPED.liquid, particle_radius=radius, spawn_gap=gap))
        with time_limit(30.0), pytest.raises(SceneConfigError, match=r"liquid\.particle_radius"):
            KitchenSim(bad, target="bowl", distractor_count=0).reset(0)


def test_overrides_set_existing_keys_only_parse_as_yaml_and_change_the_identity():
    raw = apply_overrides(RAW, ["liquid.particle_count=20", "task.distractor_count=[0, 1]",
                                "physics.sleep_tolerance=null", "sequencer.pour.angle=130"])
    assert raw["liquid"]["particle_count"] == 20 and raw["task"]["distractor_count"] == [0, 1]
    assert raw["physics"]["sleep_tolerance"] is None and RAW["liquid"]["particle_count"] == 40
    for bad, expected in (("liquid.particle_cont=20", r"liquid\.particle_cont \(--set .*\) is not a key of the "
                                                      r"file; did you mean 'particle_count'\?"),
                          ("liquid.particle_count.x=1", r"is below liquid\.particle_count, which holds no keys"),
                          ("liquid.particle_count", r"is not key\.path=value"),
                          ("liquid.particle_count=[1", r"is not valid YAML")):
        with pytest.raises(ConfigError, match=expected):
            apply_overrides(RAW, [bad])
    shipped = ConfigSource.read(DEFAULT_TASK_CONFIG)
    same = ConfigSource.read(DEFAULT_TASK_CONFIG, ["liquid.particle_count=40"])
    other = ConfigSource.read(DEFAULT_TASK_CONFIG, ["liquid.particle_count=20"])
    assert shipped.sha256 == same.sha256 != other.sha256
    scene = load_scene(None, ["sequencer.pour.angle=130", "camera.fovy_deg=60", "put_away.motion.carry_speed=0.1"])
    assert scene.control.sequencer.pour.angle == pytest.approx(2.2689280275926285, abs=1e-15)
    assert scene.config.camera.fovy_deg == 60.0 and scene.config.put_away["motion"]["carry_speed"] == 0.1
    with pytest.raises(SceneConfigError, match=r"kitchen_pour\.yaml: camera\.fovy_deg is 'wide', not a number "
                                               r"\(from --set camera\.fovy_deg=wide\)"):
        load_scene(None, ["camera.fovy_deg=wide"])


def _typo_file(tmp_path: Path) -> Path:
    path = tmp_path / "typo.yaml"
    path.write_text(DEFAULT_TASK_CONFIG.read_text().replace("        body_height: [0.10, 0.12]",
                                                            "        body_heigth: [0.10, 0.12]", 1))
    return path


BAD_SCENES = {
    "typo": (["--config", "{typo}"], "typo.yaml: objects.bottle.families.wine.body_heigth is not a known object "
                                     "parameter; did you mean 'body_height'?"),
    "negative": (["--set", "liquid.particle_radius=-0.005"],
                 "kitchen_pour.yaml: liquid.particle_radius is -0.005 (from --set liquid.particle_radius=-0.005); "
                 "write a positive number"),
    "inverted": (["--set", "task.distractor_count=[2, 0]"],
                 "kitchen_pour.yaml: task.distractor_count is the range [2, 0], whose low end is above its high end "
                 "(from --set task.distractor_count=[2, 0])"),
    "wrong type": (["--set", "camera.fovy_deg=wide"], "kitchen_pour.yaml: camera.fovy_deg is 'wide', not a number "
                                                      "(from --set camera.fovy_deg=wide); write a number"),
    "unknown path": (["--set", "sequencer.grasp.sped=0.1"],
                     "kitchen_pour.yaml: sequencer.grasp.sped (--set sequencer.grasp.sped=0.1) is not a key of the "
                     "file; did you mean 'speed'?"),
}
# run_demo.py reads every section; the dataset and picture tools the simulator's and the objects' (the layers
# above the simulator are not theirs to import) and every key path of an override
ABOVE_SIM = {"wrong type, a layer above": (["--set", "put_away.motion.carry_speed=[1]"],
                                           "kitchen_pour.yaml: put_away.motion.carry_speed is [1], not a number "
                                           "(from --set put_away.motion.carry_speed=[1]); write a number")}


def _main(command: str, argv: list[str]) -> int:
    """A command's exit code, run in this process as its console entry point runs it."""
    if command in ("run_demo", "put_away", "evaluation"):
        import run_demo

        return run_demo.main(argv)
    from perception import generate, overview

    try:
        (generate if command == "generate" else overview).main(argv)
    except SystemExit as stop:
        return int(stop.code)
    return 0


COMMANDS = {"run_demo": [], "put_away": ["--task", "put_away", "--perception", "oracle"],
            "evaluation": ["--episodes", "3", "--perception", "oracle"], "generate": [], "overview": []}


@pytest.mark.parametrize("command", COMMANDS)
def test_every_scene_command_refuses_a_bad_config_or_set_with_one_line_and_exit_2(tmp_path, capsys, command):
    extra = ["--report", str(tmp_path / "r.json")] if command == "evaluation" else []
    extra += ["--out", str(tmp_path / "out")] if command in ("generate", "overview") else []
    bad = {**BAD_SCENES, **(ABOVE_SIM if command in ("run_demo", "put_away", "evaluation") else {})}
    for flags, expected in bad.values():
        flags = [f.format(typo=_typo_file(tmp_path)) for f in flags]
        with time_limit(60.0):
            code = _main(command, [*COMMANDS[command], *extra, *flags])
        lines = capsys.readouterr().err.strip().splitlines()
        assert code == 2 and len(lines) == 1 and expected in lines[0], (flags, lines)
    assert not list(tmp_path.glob("r.*")) and not (tmp_path / "out").exists()  # refused before any work


def test_a_target_the_scene_file_does_not_name_is_one_line_and_exit_2(capsys):
    import run_demo

    assert run_demo.main(["--target", "cup", "--set", "task.targets=[bowl, pan]"]) == 2
    assert capsys.readouterr().err.strip().splitlines() == [
        f"run_demo.py: error: unknown target container 'cup' ({DEFAULT_TASK_CONFIG}: task.targets); choose one of "
        "['bowl', 'pan']"]


@pytest.mark.slow
def test_run_demo_exits_2_as_a_process_too():
    import subprocess
    import sys

    done = subprocess.run([sys.executable, "run_demo.py", "--set", "liquid.particle_count=forty"],
                          cwd=Path(__file__).resolve().parents[1], capture_output=True, text=True, timeout=120)
    assert done.returncode == 2 and done.stderr.strip().splitlines() == [
        f"run_demo.py: error: {DEFAULT_TASK_CONFIG}: liquid.particle_count is 'forty', not a whole number (from "
        "--set liquid.particle_count=forty); write a whole number"], done.stderr


def test_an_evaluation_hands_the_scene_to_every_episode_and_its_identity_is_the_effective_config(tmp_path):
    from pour.evaluate import EpisodeJob, identity_of, run_evaluation

    echo = "tests.fake_episodes:run_echo_config"
    jobs = [EpisodeJob(s, "oracle", runner=echo, config_overrides=("liquid.particle_count=20",)) for s in range(2)]
    records = run_evaluation(jobs, tmp_path / "eval.jsonl", progress=False)
    assert [r["config_overrides"] for r in records] == [["liquid.particle_count=20"]] * 2
    # every record names its scene as the command line did, whatever the episode returns (a rerun passes them)
    mine = tmp_path / "my_scene.yaml"
    mine.write_text(DEFAULT_TASK_CONFIG.read_text())
    plain = [EpisodeJob(0, "oracle", runner="tests.fake_episodes:run", config=str(mine),
                        config_overrides=("liquid.particle_count=20",))]
    stamped = run_evaluation(plain, tmp_path / "plain.jsonl", progress=False)[0]
    assert (stamped["config"], stamped["config_overrides"]) == (str(mine), ["liquid.particle_count=20"])
    ours, shipped = identity_of(jobs[0]), identity_of(EpisodeJob(0, "oracle", runner=echo))
    assert ours.scene_sha256 == ConfigSource.read(DEFAULT_TASK_CONFIG, ["liquid.particle_count=20"]).sha256
    assert shipped.scene_sha256 == ConfigSource.read(DEFAULT_TASK_CONFIG).sha256 != ours.scene_sha256
    bad = [EpisodeJob(s, "oracle", runner=echo, config_overrides=("liquid.particle_count=-1",)) for s in range(2)]
    with pytest.raises(SceneConfigError, match=r"liquid\.particle_count is -1 \(from --set "
                                               r"liquid\.particle_count=-1\); write a number >= 0"):
        run_evaluation(bad, tmp_path / "bad.jsonl", progress=False)
    assert not (tmp_path / "bad.jsonl").exists() or not (tmp_path / "bad.jsonl").read_text()


def test_a_resume_with_another_set_is_another_run_and_error_lines_of_another_scene_never_block(tmp_path):
    from pour.evaluate import EpisodeJob, ResultsConflict, run_evaluation

    results = tmp_path / "eval.jsonl"
    broken = [EpisodeJob(s, "broken", runner="tests.fake_episodes:run",
                         config_overrides=("liquid.particle_count=20",)) for s in range(3)]
    assert all(r["failure_reason"] == "error" for r in run_evaluation(broken, results, progress=False))
    fixed = [EpisodeJob(s, "broken", runner="tests.fake_episodes:run_echo_config") for s in range(3)]
    assert [r["failure_reason"] for r in run_evaluation(fixed, results, progress=False)] == [None] * 3
    assert len(results.read_text().splitlines()) == 6
    with pytest.raises(ResultsConflict, match="scene_sha256"):  # a result of another scene still refuses a merge
        run_evaluation([EpisodeJob(0, "broken", runner="tests.fake_episodes:run_echo_config",
                                   config_overrides=("liquid.particle_count=20",))], results, progress=False)
    assert json.loads(results.read_text().splitlines()[-1])["failure_reason"] is None


def test_an_episode_builds_its_simulator_from_the_scene_its_options_name():
    from pour.episode import Episode, EpisodeOptions

    episode = Episode(0, EpisodeOptions(config_overrides=("liquid.particle_count=20", "camera.fovy_deg=50")))
    assert episode.sim.config.liquid.particle_count == 20 and episode.sim.config.camera.fovy_deg == 50.0
    assert Episode(0, EpisodeOptions()).sim.config.liquid.particle_count == RAW["liquid"]["particle_count"]


@pytest.mark.slow
def test_overview_and_generate_render_the_scene_the_overrides_describe(tmp_path):
    import cv2

    from perception import generate, overview

    out = tmp_path / "overview.png"
    overview.main(["--set", "camera.width=320", "--set", "camera.height=240", "--out", str(out)])
    assert cv2.imread(str(out)).shape[:2] == (240, 3 * 320)
    root = tmp_path / "data"
    generate.main(["--train", "1", "--val", "0", "--test", "0", "--out", str(root),
                   "--set", "camera.width=320", "--set", "camera.height=240"])
    assert cv2.imread(str(next((root / "train" / "rgb").glob("*.png")))).shape[:2] == (240, 320)
    meta = json.loads((root / "train" / "meta.json").read_text())
    assert meta["scene"].endswith("--set camera.width=320 --set camera.height=240")
    assert meta["scene_sha256"] == ConfigSource.read(DEFAULT_TASK_CONFIG, ["camera.width=320",
                                                                          "camera.height=240"]).sha256
