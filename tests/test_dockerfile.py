"""The BlueOS extension image (the repository's Dockerfile) against BlueOS's own rules.

BlueOS's extension manager reads an image's LABELs (docs/BLUEOS.md "The labels" cites the
rules): `version` a semver, `permissions` a body of Docker's container-create call, `type`
one of the extension types, `tags` lower-case words, `authors`, `company` and `links` as
JSON, `readme` a URL, `requirements` the BlueOS core it needs. Its command must be one the
companion accepts: it is parsed here by the companion's own argument parser.
"""

from __future__ import annotations

import json
import re
import shlex
from pathlib import Path
from typing import Any

import pytest

import companion
from companion.cli import build_parser

ROOT = Path(__file__).resolve().parent.parent
DOCKERFILE = ROOT / "Dockerfile"

#: Every label the extension manager reads (BlueOS-Extensions-Repository README).
BLUEOS_LABELS = {"version", "permissions", "type", "tags", "links", "authors", "company",
                 "readme", "requirements"}  # fmt: skip
#: The labels that are JSON; the others are plain strings.
JSON_LABELS = {"permissions", "tags", "links", "authors", "company"}
#: The extension types the repository README lists ("should be one of"); BlueOS's models
#: accept these and more (theme, education): this is the set every version agrees on.
EXTENSION_TYPES = {"device-integration", "example", "tool", "other"}
#: semver.org's regular expression for a version (2.0.0).
SEMVER = re.compile(
    r"^(0|[1-9]\d*)\.(0|[1-9]\d*)\.(0|[1-9]\d*)"
    r"(?:-((?:0|[1-9]\d*|\d*[a-zA-Z-][0-9a-zA-Z-]*)(?:\.(?:0|[1-9]\d*|\d*[a-zA-Z-][0-9a-zA-Z-]*))*))?"
    r"(?:\+([0-9a-zA-Z-]+(?:\.[0-9a-zA-Z-]+)*))?$"
)
#: The top-level fields of Docker Engine API's ContainerCreate body (v1.41).
CREATE_BODY_KEYS = {
    "Hostname", "Domainname", "User", "AttachStdin", "AttachStdout", "AttachStderr",
    "ExposedPorts", "Tty", "OpenStdin", "StdinOnce", "Env", "Cmd", "Healthcheck",
    "ArgsEscaped", "Image", "Volumes", "WorkingDir", "Entrypoint", "NetworkDisabled",
    "MacAddress", "OnBuild", "Labels", "StopSignal", "StopTimeout", "Shell", "HostConfig",
    "NetworkingConfig",
}  # fmt: skip
#: The HostConfig fields an extension may reasonably set (a subset of Docker's).
HOST_CONFIG_KEYS = {
    "Binds", "NetworkMode", "ExtraHosts", "PortBindings", "Privileged", "Devices",
    "CapAdd", "CapDrop", "RestartPolicy", "Memory", "NanoCpus", "CpuShares", "LogConfig",
    "ReadonlyRootfs", "Tmpfs", "Mounts", "SecurityOpt", "ShmSize", "Ulimits",
}  # fmt: skip
#: What BlueOS's helper and services hold (docs/BLUEOS.md "On the vehicle"): the page avoids them.
BLUEOS_RESERVED_PORTS = {6040, 8000, 9001, 9002, *range(9100, 9153)}
#: The documented bridge-network form that reaches the host (Docker's host-gateway).
HOST_GATEWAY = "host.docker.internal:host-gateway"


def instructions(text: str) -> list[tuple[str, str]]:
    """The Dockerfile's instructions as (NAME, arguments), the way Docker reads them:
    comment lines dropped, a line ending in a backslash continued on the next."""
    out: list[tuple[str, str]] = []
    pending = ""
    for line in text.splitlines():
        if line.lstrip().startswith("#"):
            continue
        if line.endswith("\\"):
            pending += line[:-1]
            continue
        whole = (pending + line).strip()
        pending = ""
        if whole:
            name, _, rest = whole.partition(" ")
            out.append((name.upper(), rest.strip()))
    assert not pending, "the Dockerfile ends inside a continued line"
    return out


def labels(text: str) -> dict[str, str]:
    found: dict[str, str] = {}
    for name, rest in instructions(text):
        if name != "LABEL":
            continue
        for word in shlex.split(rest):
            key, sep, value = word.partition("=")
            assert sep, f"LABEL {word!r}: Docker's key=value form expected"
            assert key not in found, f"LABEL {key} given twice"
            found[key] = value
    return found


def strict_json(text: str, what: str) -> Any:
    """json.loads refusing NaN and Infinity too (not JSON); trailing commas and comments
    (which BlueOS's own example shows) fail in json.loads already."""

    def refuse(constant: str) -> None:
        raise ValueError(f"{what}: {constant} is not JSON")

    return json.loads(text, parse_constant=refuse)


def exec_form(name: str) -> list[str]:
    found = [rest for n, rest in instructions(DOCKERFILE.read_text()) if n == name]
    assert len(found) == 1, f"one {name} expected"
    argv = strict_json(found[0], name)
    assert isinstance(argv, list) and all(isinstance(a, str) for a in argv), (
        f"{name} in exec form (a JSON list of strings): no shell between BlueOS and the process"
    )
    return argv


LABELS = labels(DOCKERFILE.read_text())
CMD = exec_form("CMD")


def test_the_parser_reads_docker_continuations_and_quotes() -> None:
    text = "FROM x\n# LABEL no=1\nLABEL a='{\\\n  \"k\": [1, 2]\\\n}' b=\"two words\"\n"
    assert labels(text) == {"a": '{  "k": [1, 2]}', "b": "two words"}
    with pytest.raises(json.JSONDecodeError):  # BlueOS's example has a trailing comma
        strict_json('{"website": "https://x",}', "links")
    with pytest.raises(ValueError, match="NaN"):
        strict_json('{"a": NaN}', "x")


def test_the_image_carries_every_label_blueos_reads_json_where_json() -> None:
    assert set(LABELS) >= BLUEOS_LABELS
    for name in JSON_LABELS:
        strict_json(LABELS[name], name)
    for name in BLUEOS_LABELS - JSON_LABELS:
        with pytest.raises(json.JSONDecodeError):
            json.loads(LABELS[name])  # a plain string, not a JSON string in quotes


def test_version_is_the_packages_own_semver() -> None:
    assert SEMVER.match(LABELS["version"]), LABELS["version"]
    assert LABELS["version"] == companion.__version__
    pyproject = (ROOT / "pyproject.toml").read_text()
    assert re.search(rf'^version = "{re.escape(LABELS["version"])}"$', pyproject, re.M)


def test_type_tags_authors_company_links_and_readme_follow_the_repositorys_rules() -> None:
    assert LABELS["type"] in EXTENSION_TYPES
    tags = strict_json(LABELS["tags"], "tags")
    # lower-case alphanumerics with dashes, at most 10 (validate_filter_tags keeps only those)
    assert isinstance(tags, list) and 1 <= len(tags) <= 10
    assert all(isinstance(t, str) and re.fullmatch(r"[a-z0-9]+(-[a-z0-9]+)*", t) for t in tags)
    authors = strict_json(LABELS["authors"], "authors")
    assert isinstance(authors, list) and authors
    for author in authors:
        assert set(author) == {"name", "email"} and all(isinstance(v, str) for v in author.values())
    company = strict_json(LABELS["company"], "company")
    assert isinstance(company["name"], str) and set(company) <= {"name", "about", "email"}
    links = strict_json(LABELS["links"], "links")
    assert isinstance(links, dict) and links
    assert all(isinstance(v, str) and v.startswith("https://") for v in links.values())
    assert LABELS["readme"].startswith("https://") and LABELS["readme"].endswith("README.md")


def test_requirements_name_the_blueos_core_it_needs() -> None:
    assert LABELS["requirements"] == "core >= 1.1"


def test_permissions_are_a_create_body_with_the_network_and_the_bind() -> None:
    body = strict_json(LABELS["permissions"], "permissions")
    assert isinstance(body, dict) and set(body) <= CREATE_BODY_KEYS
    host = body["HostConfig"]
    assert set(host) <= HOST_CONFIG_KEYS
    # the router's loopback endpoint is reachable on the host network only; the other form
    # reaches the host through Docker's gateway, and the endpoint must then listen there
    on_host_network = host.get("NetworkMode") == "host"
    assert on_host_network or HOST_GATEWAY in host.get("ExtraHosts", [])
    connect = CMD[CMD.index("--connect") + 1]
    scheme, address, port = connect.split(":")
    assert (scheme, port) == ("tcp", "5777")  # BlueOS's "Internal Link" TCP server
    assert address == ("127.0.0.1" if on_host_network else "host.docker.internal")
    # one bind: the extension's own folder on the vehicle, mounted at /data
    (bind,) = host["Binds"]
    source, target, *mode = bind.split(":")
    assert source.startswith("/usr/blueos/extensions/") and target == "/data"
    assert mode in ([], ["rw"])
    if on_host_network:
        assert "PortBindings" not in host  # nothing to map on the host's own network


def test_the_command_is_a_companion_run_that_keeps_its_state_on_the_bind() -> None:
    assert exec_form("ENTRYPOINT") == ["selos-entrypoint"]
    assert CMD[:2] == ["selos-companion", "run"]
    # the whole command, as the image runs it, by the real parser
    args = build_parser().parse_args(CMD[1:])
    assert args.command == "run" and not args.engage  # the pilot chooses GUIDED
    assert args.http == "0.0.0.0:8780"  # the operator's page (docs/OPERATOR_PAGE.md)
    copied = {rest.split()[-1] for n, rest in instructions(DOCKERFILE.read_text()) if n == "COPY"}
    assert args.config in copied
    assert args.params.startswith("/data/") and args.log_dir.startswith("/data/")
    # rotated: the folder never holds more than the documented 1.5 GB (24 x 64 MB)
    assert args.log_max_mb * args.log_keep <= 1536 and args.log_max_minutes == 30


def test_the_operator_page_listens_on_a_port_blueos_leaves_free() -> None:
    host_port = CMD[CMD.index("--http") + 1]
    host, _, port = host_port.rpartition(":")
    assert host == "0.0.0.0" and int(port) not in BLUEOS_RESERVED_PORTS
    exposed = [rest for n, rest in instructions(DOCKERFILE.read_text()) if n == "EXPOSE"]
    assert exposed == [f"{port}/tcp"]
