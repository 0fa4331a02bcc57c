"""Hostile and unsupported URDFs and overlays: one line naming the file, element and line; exit 2.

Each case is read by ``usmc verify`` (and ``usmc models``) in-process; none may print a
traceback or get as far as a derivation.  The entity-expansion bomb and the 10 MB file are
refused before the XML is expanded or read.
"""

from __future__ import annotations

import pytest
from typer.testing import CliRunner

from usmc.cli import app
from usmc.errors import ModelError
from usmc.models import load_model
from usmc.models.urdf_xml import MAX_BYTES

RUNNER = CliRunner()

LINK = """  <link name="{name}"><inertial><mass value="{mass}"/>
    <inertia ixx="{ixx}" iyy="0.1" izz="0.1" ixy="{ixy}" ixz="0" iyz="0"/></inertial></link>
"""


def _link(name: str, mass: float = 1.0, ixx: float = 0.1, ixy: float = 0.0) -> str:
    return LINK.format(name=name, mass=mass, ixx=ixx, ixy=ixy)


def _joint(name: str, parent: str, child: str, kind: str = "continuous", extra: str = "") -> str:
    return (
        f'  <joint name="{name}" type="{kind}"><parent link="{parent}"/><child link="{child}"/>'
        f'<axis xyz="0 1 0"/>{extra}</joint>\n'
    )


TRANSMISSION = """  <transmission name="t"><type>transmission_interface/SimpleTransmission</type>
    <joint name="j1"/><actuator name="a"/></transmission>
"""


def _robot(body: str) -> str:
    return f'<?xml version="1.0"?>\n<robot name="r">\n  <link name="world"/>\n{body}</robot>\n'


GOOD = _link("a") + _joint("j1", "world", "a") + TRANSMISSION

BOMB = """<?xml version="1.0"?>
<!DOCTYPE lolz [
 <!ENTITY lol "lol">
 <!ENTITY lol2 "&lol;&lol;&lol;&lol;&lol;&lol;&lol;&lol;&lol;&lol;">
 <!ENTITY lol3 "&lol2;&lol2;&lol2;&lol2;&lol2;&lol2;&lol2;&lol2;&lol2;&lol2;">
 <!ENTITY lol4 "&lol3;&lol3;&lol3;&lol3;&lol3;&lol3;&lol3;&lol3;&lol3;&lol3;">
 <!ENTITY lol5 "&lol4;&lol4;&lol4;&lol4;&lol4;&lol4;&lol4;&lol4;&lol4;&lol4;">
 <!ENTITY lol6 "&lol5;&lol5;&lol5;&lol5;&lol5;&lol5;&lol5;&lol5;&lol5;&lol5;">
 <!ENTITY lol7 "&lol6;&lol6;&lol6;&lol6;&lol6;&lol6;&lol6;&lol6;&lol6;&lol6;">
 <!ENTITY lol8 "&lol7;&lol7;&lol7;&lol7;&lol7;&lol7;&lol7;&lol7;&lol7;&lol7;">
 <!ENTITY lol9 "&lol8;&lol8;&lol8;&lol8;&lol8;&lol8;&lol8;&lol8;&lol8;&lol8;">
]>
<robot name="&lol9;"><link name="world"/></robot>
"""

EXTERNAL = """<?xml version="1.0"?>
<!DOCTYPE robot SYSTEM "http://example.com/robot.dtd">
<robot name="r"><link name="world"/></robot>
"""

CASES = {
    "malformed XML": (
        '<?xml version="1.0"?>\n<robot name="r">\n  <link name="a">\n</robot>\n',
        r"line 4: malformed XML \(mismatched tag\)",
    ),
    "not a robot": ('<?xml version="1.0"?>\n<sdf/>\n', r"line 2: root element is <sdf> \(expected <robot>\)"),
    "missing inertial": (
        _robot('  <link name="a"/>\n' + _joint("j1", "world", "a") + TRANSMISSION),
        r"line 4: <link name='a'>: has no <inertial> but joint 'j1' moves it",
    ),
    "joint cycle": (
        _robot(_link("a") + _link("b") + _joint("j1", "a", "b") + _joint("j2", "b", "a") + _joint("j0", "world", "a")),
        r"<joint name='j0'>: link 'a' already has the parent joint 'j2' \(line \d+\): closed kinematic chains",
    ),
    "pure cycle": (
        '<robot name="r">\n' + _link("a") + _link("b") + _joint("j1", "a", "b") + _joint("j2", "b", "a") + "</robot>",
        r"line 6: <joint name='j1'>: the joints form a cycle \(no root link\)",
    ),
    "closed chain": (
        _robot(
            _link("a") + _link("b") + _joint("j1", "world", "a") + _joint("j2", "world", "b") + _joint("j3", "a", "b")
        ),
        r"<joint name='j3'>: link 'b' already has the parent joint 'j2' .*closed kinematic chains are not supported",
    ),
    "negative mass": (
        _robot(_link("a", mass=-1.0) + _joint("j1", "world", "a") + TRANSMISSION),
        r"line 4: <mass>: mass -1.0 is negative \(expected >= 0 kg\)",
    ),
    "indefinite inertia": (
        _robot(_link("a", ixy=0.5) + _joint("j1", "world", "a") + TRANSMISSION),
        r"line 5: <inertia>: inertia tensor is indefinite \(eigenvalues -0.4, 0.1, 0.6; expected >= 0\)",
    ),
    "unknown joint type": (
        _robot(_link("a") + _joint("j1", "world", "a", kind="ball") + TRANSMISSION),
        r"line 6: <joint name='j1'>: unknown joint type 'ball' \(expected revolute, continuous, prismatic or fixed\)",
    ),
    "mimic joint": (
        _robot(
            _link("a")
            + _link("b")
            + _joint("j1", "world", "a")
            + _joint("j2", "a", "b", extra='<mimic joint="j1"/>')
            + TRANSMISSION
        ),
        r"line 9: <mimic>: joint 'j2' mimics another joint: mimic joints are not supported",
    ),
    "floating base without overlay": (
        _robot(_link("a") + _joint("j1", "world", "a", kind="floating")),
        r"line 6: <joint name='j1'>: a floating joint needs an overlay with \[base\] xyz and rpy",
    ),
    "not a number": (
        _robot(_link("a").replace('value="1.0"', 'value="heavy"') + _joint("j1", "world", "a") + TRANSMISSION),
        r"line 4: <mass>: value='heavy' is not 1 numbers",
    ),
    "undeclared link": (
        _robot(_link("a") + _joint("j1", "world", "b") + TRANSMISSION),
        r"line 6: <child>: link 'b' is not declared",
    ),
    "revolute without limit": (
        _robot(_link("a") + _joint("j1", "world", "a", kind="revolute") + TRANSMISSION),
        r"line 6: <joint name='j1'>: a revolute joint needs <limit effort=\.\.\. velocity=\.\.\.>",
    ),
    "nothing actuated": (
        _robot(_link("a") + _joint("j1", "world", "a")),
        r"no actuated joint \(expected <transmission>",
    ),
    "entity bomb": (BOMB, r"line 2: a DOCTYPE declaration is not accepted"),
    "external DTD": (EXTERNAL, r"line 2: a DOCTYPE declaration is not accepted"),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_hostile_urdf_is_one_line_exit_2(case, tmp_path):
    text, pattern = CASES[case]
    path = tmp_path / "robot.urdf"
    path.write_text(text)
    with pytest.raises(ModelError, match=pattern):
        load_model(str(path))
    for command in ("verify", "models"):
        result = RUNNER.invoke(app, [command, str(path)])
        assert result.exit_code == 2, (case, result.output)
        lines = result.stderr.strip().splitlines()
        assert len(lines) == 1 and "Traceback" not in result.output, result.output
        assert str(path) in lines[0]


def test_ten_megabyte_file_is_refused_before_reading(tmp_path):
    path = tmp_path / "huge.urdf"
    with open(path, "wb") as fh:
        fh.write(_robot(GOOD).encode())
        fh.write(b"<!--" + b"x" * 10_000_000 + b"-->")
    result = RUNNER.invoke(app, ["verify", str(path)])
    assert result.exit_code == 2
    assert result.stderr.strip() == (
        f"usmc: error: {path}: file is 10.0 MB (expected at most {MAX_BYTES / 1e6:g} MB: meshes are not read, "
        "a URDF's kinematics and inertials are far smaller)"
    )


def test_good_urdf_loads(tmp_path):
    path = tmp_path / "robot.urdf"
    path.write_text(_robot(GOOD))
    model = load_model(str(path))
    assert model.coordinates == ("j1",) and model.inputs == ("tau_j1",)


OVERLAY_CASES = {
    "unknown key": ("colour = 1\n", r"robot.usmc.toml: colour: unknown key"),
    "bad address": ('[parameters]\nm = "a.weight"\n', r"parameters.m: 'a.weight' is not an address"),
    "unknown link": ('[parameters]\nm = "b.mass"\n', r"parameters: 'b.mass': no link or joint 'b' with a field 'mass'"),
    "unknown joint": (
        '[inputs]\nactuated = ["elbow"]\n',
        r"inputs.actuated: 'elbow' is not a moving joint \(has: j1\)",
    ),
    "bad expression": ('[quantities]\n"a.ixx" = "0.1*mass"\n', r"quantities.a.ixx: position 4: unknown name 'mass'"),
    "map shape": ('[inputs]\nnames = ["u"]\nmap = [["1", "0"]]\n', r"inputs.map: must be 1 x 1"),
    "TOML syntax": ("[inputs\n", r"robot.usmc.toml: TOML syntax error"),
    "unknown unit key": ('[units]\nmass = "kg"\n', r"units.mass: is not a parameter, coordinate or input"),
    "above the base": ('[parameters]\nm = "world.mass"\n', r"parameters: 'world.mass': link 'world' has no <inertial>"),
}


@pytest.mark.parametrize("case", sorted(OVERLAY_CASES))
def test_bad_overlay_is_one_line_exit_2(case, tmp_path):
    text, pattern = OVERLAY_CASES[case]
    path = tmp_path / "robot.urdf"
    path.write_text(_robot(GOOD))
    (tmp_path / "robot.usmc.toml").write_text(text)
    with pytest.raises(ModelError, match=pattern):
        load_model(str(path))
    result = RUNNER.invoke(app, ["models", str(path)])
    assert result.exit_code == 2 and len(result.stderr.strip().splitlines()) == 1, result.output


def test_overlay_flag_names_another_file(tmp_path):
    path = tmp_path / "robot.urdf"
    path.write_text(_robot(_link("a") + _joint("j1", "world", "a")))
    other = tmp_path / "drive.toml"
    other.write_text('[inputs]\nactuated = ["j1"]\n[parameters]\nm_a = "a.mass"\n')
    result = RUNNER.invoke(app, ["models", str(path), "--overlay", str(other), "--json"])
    assert result.exit_code == 0, result.output
    assert '"m_a"' in result.stdout and '"tau_j1"' in result.stdout
    result = RUNNER.invoke(app, ["models", "cart-pole", "--toml"])
    assert result.exit_code == 2 and "--toml: needs a URDF model" in result.stderr


def test_xacro_and_oversized_trees_are_refused(tmp_path):
    xacro = tmp_path / "robot.urdf.xacro"
    xacro.write_text(
        '<robot name="r" xmlns:xacro="http://www.ros.org/wiki/xacro">\n'
        '  <xacro:property name="l" value="1"/>\n</robot>\n'
    )
    with pytest.raises(
        ModelError, match=r"line 2: <xacro:property name='l'>: is a xacro macro \(expected a plain URDF"
    ):
        load_model(str(xacro))
    from usmc.models.urdf_model import MAX_JOINTS

    n = MAX_JOINTS + 1
    body = "".join(
        _link(f"l{k}") + _joint(f"j{k}", "world" if k == 1 else f"l{k - 1}", f"l{k}") for k in range(1, n + 1)
    )
    big = tmp_path / "long.urdf"
    big.write_text(_robot(body + TRANSMISSION))
    with pytest.raises(ModelError, match=rf"long.urdf: {n} moving joints \(expected at most {MAX_JOINTS}"):
        load_model(str(big))


def test_a_urdf_without_the_suffix_is_read_as_a_urdf(tmp_path):
    path = tmp_path / "robot.xml"
    path.write_text(_robot(GOOD))
    result = RUNNER.invoke(app, ["models", str(path), "--json"])
    assert result.exit_code == 0, result.output
    assert '"tau_j1"' in result.stdout
