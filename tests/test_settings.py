"""model/settings.py: flags and TOML keys generated from one settings dataclass (LiveConfig),
`umsd live`'s stream settings (K, hop, lookahead) reaching the stylizer, and the renamed
`--steps` flags (`--train-steps`, `--sampling-steps`) with their deprecated alias."""
from __future__ import annotations

import argparse
import asyncio
import dataclasses
import importlib

import pytest

from umsd_live.model.settings import flag_of, flags_of, toml_keys
from umsd_live.runtime import live
from umsd_live.runtime.cli import COMMANDS, main
from umsd_live.runtime.server import LiveConfig


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="umsd live")
    live.add_arguments(p)
    return p


def _flags(p: argparse.ArgumentParser) -> dict[str, str]:
    """option string -> dest"""
    return {o: a.dest for a in p._actions for o in a.option_strings}


def test_every_live_config_field_has_a_flag_and_a_toml_key():
    fields = {f.name: f for f in dataclasses.fields(LiveConfig)}
    internal = {n for n, f in fields.items() if f.metadata.get("internal")}
    assert internal == {"host", "web_dir"}  # derived from bind_all; the tests' viewer folder
    flags = _flags(_parser())
    assert toml_keys(LiveConfig) == set(fields) - internal
    for name in set(fields) - internal:
        assert flags.get(flag_of(fields[name])) == name, name
        assert fields[name].metadata["help"], name
    # the renamed/old spellings, and the new stream settings
    for flag, dest in (("--input", "inputs"), ("--record", "record_dir"), ("--allow-host", "allowed_hosts"),
                       ("--no-compile", "compile"), ("--no-ground", "ground"), ("--stats-every", "stats_every_s"),
                       ("--sampling-steps", "sampling_steps"), ("--hop", "hop"), ("--lookahead", "lookahead"),
                       ("--steps", "sampling_steps"), ("--config", "config")):
        assert flags[flag] == dest
    assert set(flags) - {"-h", "--help", "--config", "--steps"} == {flag_of(fields[n]) for n in set(fields) - internal}


def test_stream_setting_defaults_are_stream_settings_defaults():
    from umsd_live.runtime.stream import StreamSettings

    s, c = StreamSettings(), LiveConfig()
    assert (c.sampling_steps, c.hop, c.lookahead) == (s.steps, s.hop, s.lookahead) == (2, 1, 0)


def test_toml_and_flags(tmp_path):
    p = _parser()
    toml = tmp_path / "live.toml"
    toml.write_text('hop = 3\nlookahead = 1\nsampling_steps = 4\nmax_load = 0.5\ninputs = ["demo:30", {spec = "demo", name = "b"}]\n')
    cfg, extra = live.load_settings(p.parse_args(["--config", str(toml), "--hop", "2"]))
    assert (cfg.hop, cfg.lookahead, cfg.sampling_steps, cfg.max_load) == (2, 1, 4, 0.5)  # the flag wins
    assert cfg.inputs == [{"spec": "demo:30"}, {"spec": "demo", "name": "b"}]
    assert extra == {"checkpoint": None, "passthrough": False}
    cfg, _ = live.load_settings(p.parse_args([]))
    assert cfg == LiveConfig()
    with pytest.raises(dataclasses.FrozenInstanceError):
        cfg.hop = 2


def _one_line_error(tmp_path, capsys, text: str | None, argv: list[str]) -> str:
    if text is not None:
        toml = tmp_path / "live.toml"
        toml.write_text(text)
        argv = ["--config", str(toml), *argv]
    assert main(["live", *argv]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("umsd live: "), err
    return err


def test_unknown_toml_key_is_one_line_naming_it(tmp_path, capsys):
    err = _one_line_error(tmp_path, capsys, "hop = 1\nsampling_stpes = 2\n", [])
    assert "unknown key(s) sampling_stpes" in err and "known:" in err and "lookahead" in err


@pytest.mark.parametrize("text,argv,why", [
    ("hop = 0\n", [], "hop must be in [1, 16], got 0"),
    (None, ["--hop", "17"], "hop must be in [1, 16], got 17"),
    (None, ["--lookahead", "-1"], "lookahead must be in [0, 16], got -1"),
    (None, ["--sampling-steps", "3"], "sampling_steps must be one of 1, 2, 4, got 3"),
    ('hop = "2"\n', [], "hop must be int, got '2'"),
    ("http_port = 1.5\n", [], "http_port must be int | None, got 1.5"),
    ('style = 3\n', [], "style must be str | None, got 3"),
    ('compile = "no"\n', [], "compile must be true or false, got 'no'"),
    ('inputs = "demo"\n', [], "inputs must be a list"),
])
def test_bad_value_is_one_line(tmp_path, capsys, text, argv, why):
    assert why in _one_line_error(tmp_path, capsys, text, argv)


def test_live_runs_with_the_stream_settings_it_was_given(tmp_path, monkeypatch, capsys):
    """`umsd live --sampling-steps 1 --hop 2 --lookahead 0 --no-condition --duration 2` in process, on the default
    checkpoint, all outputs on loopback or off: the stylizer it ran with has those settings, and it
    published frames (recorded to a BVH)."""
    pytest.importorskip("umsd_live.runtime.stream")
    seen = {}
    real = live.choose_stylizer

    def spy(*a, **kw):
        st, why = real(*a, **kw)
        seen["stylizer"] = st
        return st, why

    monkeypatch.setattr(live, "choose_stylizer", spy)
    out = tmp_path / "styled.bvh"
    args = _parser().parse_args(["--sampling-steps", "1", "--hop", "2", "--lookahead", "0", "--duration", "2",
                                 "--no-compile", "--zmq-pub", "off", "--vmc-out", "off", "--http-port", "0",
                                 "--osc-control-port", "0", "--stats-every", "0", "--input", "demo:30",
                                 "--record", str(out), "--no-condition"])
    cfg, extra = live.load_settings(args)
    assert asyncio.run(live._main(cfg, extra)) == 0
    st = seen["stylizer"]
    assert st.settings.steps == 1 and st.settings.hop == 2 and st.settings.lookahead == 0
    assert st.settings.condition is False
    assert len(st.timesteps) == 1 and st.engine.hop == 2
    printed = capsys.readouterr().out
    assert "UMSD streaming model" in printed and f"recorded {out}" in printed
    assert "  K = 1 sampling steps, hop 2, lookahead 0 (--sampling-steps, --hop, --lookahead)\n" in printed
    n = int(printed.split(f"recorded {out} (")[1].split(" frames")[0])
    assert n > 20  # two seconds of a 30 fps demo, less the warm-up's start


def test_live_steps_alias_warns_and_sets_sampling_steps(capsys):
    args = _parser().parse_args(["--steps", "4"])
    assert args.sampling_steps == 4
    assert capsys.readouterr().err == "umsd live: --steps is deprecated, use --sampling-steps\n"
    assert live.load_settings(args)[0].sampling_steps == 4


@pytest.mark.parametrize("command,new", [
    ("train", "--train-steps"), ("distill", "--train-steps"), ("transfer", "--sampling-steps"),
    ("eval", "--sampling-steps"), ("stream", "--sampling-steps"), ("eval-stream", "--sampling-steps"),
])
def test_renamed_steps_flags(command, new, capsys):
    mod = importlib.import_module(COMMANDS[command][0])
    p = argparse.ArgumentParser(prog=f"umsd {command}")
    mod.add_arguments(p)
    required = {"transfer": ["--content", "c", "--style", "s", "--out", "o"],
                "stream": ["--input", "i", "--out", "o"]}.get(command, [])
    a = p.parse_args([*required, new, "4"])
    assert a.steps == 4 and capsys.readouterr().err == ""
    b = p.parse_args([*required, "--steps", "4"])
    assert vars(b) == vars(a)  # the alias lands in the same place
    assert capsys.readouterr().err == f"umsd {command}: --steps is deprecated, use {new}\n"


def _command_parser(command: str) -> tuple[argparse.ArgumentParser, type]:
    """The parser `umsd COMMAND` builds (for `umsd data`, its `check` subcommand's) and the
    command module's settings dataclass."""
    mod = importlib.import_module(COMMANDS[command][0])
    p = argparse.ArgumentParser(prog=f"umsd {command}")
    mod.add_arguments(p)
    for a in p._actions:
        if isinstance(a, argparse._SubParsersAction):
            p = a.choices["check"]
    return p, mod.SETTINGS


@pytest.mark.parametrize("command", sorted(COMMANDS))
def test_every_commands_flags_are_its_settings_fields(command):
    """For every command: the option strings (positionals by name) are exactly the settings
    dataclass's fields' flags and deprecated aliases, each landing on its field; a command without
    a TOML file gives each flag its field's default and help; `umsd live`'s TOML keys are its fields."""
    p, cls = _command_parser(command)
    assert dataclasses.is_dataclass(cls) and cls.__dataclass_params__.frozen
    fields = {f.name: f for f in dataclasses.fields(cls) if not f.metadata.get("internal")}
    got: dict[str, str] = {}
    for a in p._actions:
        if isinstance(a, argparse._HelpAction):
            continue
        for o in a.option_strings or [a.dest]:
            got[o] = a.dest
    if command == "live":
        assert got.pop("--config") == "config" and toml_keys(cls) == set(fields)
    assert got == flags_of(cls)
    assert set(got.values()) == set(fields)
    for a in p._actions:
        f = fields.get(a.dest)
        if f is None or a.option_strings and a.option_strings[0] in f.metadata["renamed"]:
            continue
        assert (a.help or "") == f.metadata["help"], a.dest
        if command != "live":
            default = f.default_factory() if f.default is dataclasses.MISSING else f.default
            assert a.default == default, a.dest
    assert [old for f in fields.values() for old in f.metadata["renamed"]] == (
        [] if command in ("data", "retarget", "bench") else ["--steps"])


def test_settings_drive_parsing_of_a_command_without_toml(capsys):
    """`umsd stream`'s StreamCommandSettings: defaults, a required flag, the style group, the choices."""
    p, cls = _command_parser("stream")
    a = p.parse_args(["--input", "i.bvh", "--out", "o.bvh", "--style-name", "proud"])
    assert (a.input, a.out, a.style_name, a.style, a.steps, a.chunk, a.strength, a.no_ground) == (
        "i.bvh", "o.bvh", "proud", None, 2, 1, 1.0, False)
    assert vars(a) == {**{f.name: f.default for f in dataclasses.fields(cls)}, "input": "i.bvh", "out": "o.bvh",
                       "style_name": "proud"}
    for argv in (["--out", "o"], ["--input", "i", "--out", "o", "--style", "s", "--style-name", "n"],
                 ["--input", "i", "--out", "o", "--sampling-steps", "3"]):
        with pytest.raises(SystemExit):
            p.parse_args(argv)
    err = capsys.readouterr().err
    assert "required: --input" in err and "not allowed with argument --style" in err and "invalid choice: 3" in err
