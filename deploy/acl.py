"""Per-vehicle access control for one router shared by a fleet (docs/security.md, "A fleet").

:func:`fleet_access_control` builds the router's ``access_control`` section for vehicles
``uuv1``, ``uuv2``, ...: the service accounts of vehicle ``V`` are ``V-planner``,
``V-estimator``, ``V-controller``, ``V-sim`` and ``V-dvl`` (:func:`account`), its operators ``V-operator``
(and any more given), and each of them may watch and inject only under ``uuv/V/**``, exactly
the keys its job needs (the same per-key rights as deploy/zenohd-secure.json5, with the
vehicle id spelled out instead of ``*``). Viewers and fleet operators are fleet-wide: viewers
watch every vehicle, fleet operators also send goals, map updates, cancels, resumes and current
fields to every vehicle.

:func:`fleet_router_config` wraps it into a whole router configuration (zenohd json5; JSON is
valid json5), written by ``python -m deploy.make_secrets DIR --vehicle uuv1 ... --acl FILE``.
Every key expression is built by :mod:`protocol.keys`.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Iterable, Mapping, Sequence
from typing import Any

from protocol import keys

#: What each service injects (ICD "Zenoh key expressions"): put keys of vehicle ``v``.
SERVICE_PUTS: dict[str, Callable[[str], list[str]]] = {
    "planner": lambda v: [keys.plan(v)],
    # the controller cancels a goal itself when an override aborts it ([controller] on_override)
    "controller": lambda v: [keys.nav(v), keys.setpoint(v), keys.origin(v), keys.cancel(v)],
    "estimator": lambda v: [keys.current(v)],
    "sim": lambda v: [keys.truth(v)],
    "dvl": lambda v: [keys.dvl(v)],
}
OPERATOR_PUTS: Callable[[str], list[str]] = lambda v: [  # noqa: E731
    keys.goal(v), keys.map_update(v), keys.cancel(v), keys.resume(v), keys.current_field(v)]
WATCH = ["declare_subscriber", "declare_liveliness_subscriber", "liveliness_query", "query"]
DELIVER = ["put", "delete", "reply", "query", "declare_subscriber", "declare_queryable",
           "liveliness_token", "declare_liveliness_subscriber", "liveliness_query"]
PRESENCE = ["liveliness_token", "declare_queryable", "reply"]


def account(vehicle: str, role: str) -> str:
    """The account name of ``role`` (a service, or ``operator``) on ``vehicle``: ``uuv1-planner``."""
    return f"{keys.check_vehicle(vehicle)}-{role}"


def _rule(rid: str, flow: str, messages: list[str], key_exprs: list[str]) -> dict[str, Any]:
    return {"id": rid, "permission": "allow", "flows": [flow], "messages": messages, "key_exprs": key_exprs}


def fleet_access_control(vehicles: Sequence[str], *,
                         operators: Mapping[str, Iterable[str]] | None = None,
                         viewers: Iterable[str] = ("viewer",),
                         fleet_operators: Iterable[str] = ()) -> dict[str, Any]:
    """The ``access_control`` section (default deny) for ``vehicles``.

    ``operators[v]``: the operator accounts of vehicle ``v`` (default ``[v-operator]``);
    ``viewers`` watch every vehicle; ``fleet_operators`` watch and steer every vehicle.
    Raises ValueError for a bad or repeated vehicle id or an account named twice."""
    vs = [keys.check_vehicle(v) for v in vehicles]
    if not vs:
        raise ValueError("vehicles: give at least one vehicle id (e.g. --vehicle uuv1)")
    if len(set(vs)) != len(vs):
        raise ValueError(f"vehicles: each vehicle id once, got {vs}")
    ops = {v: list((operators or {}).get(v, [account(v, "operator")])) for v in vs}
    viewers, fleet_operators = list(viewers), list(fleet_operators)
    named = [*(account(v, s) for v in vs for s in SERVICE_PUTS), *(o for v in vs for o in ops[v]),
             *viewers, *fleet_operators]
    if len(set(named)) != len(named):
        raise ValueError(f"account names must be distinct, got {named}")
    rules: list[dict[str, Any]] = []
    subjects: list[dict[str, Any]] = []
    policies: list[dict[str, Any]] = []
    for v in vs:
        rules += [
            _rule(f"{v}-watch", "ingress", WATCH, [keys.vehicle_all(v)]),
            _rule(f"{v}-deliver", "egress", DELIVER, [keys.vehicle_all(v)]),
            _rule(f"{v}-events", "ingress", ["put"], [keys.event(v)]),
            _rule(f"{v}-operator-out", "ingress", ["put"], OPERATOR_PUTS(v)),
        ]
        for service, puts in SERVICE_PUTS.items():
            who = account(v, service)
            rules += [_rule(f"{who}-out", "ingress", ["put"], puts(v)),
                      _rule(f"{who}-presence", "ingress", PRESENCE,
                            [keys.alive(v, service), keys.status(v, service)])]
            subjects.append({"id": who, "usernames": [who]})
            policies.append({"id": who, "subjects": [who],
                             "rules": [f"{v}-watch", f"{v}-deliver", f"{v}-events", f"{who}-out",
                                       f"{who}-presence"]})
        if ops[v]:
            subjects.append({"id": f"{v}-operators", "usernames": ops[v]})
            policies.append({"id": f"{v}-operators", "subjects": [f"{v}-operators"],
                             "rules": [f"{v}-watch", f"{v}-deliver", f"{v}-operator-out"]})
    rules += [_rule("fleet-watch", "ingress", WATCH, [keys.fleet_all()]),
              _rule("fleet-deliver", "egress", DELIVER, [keys.fleet_all()])]
    if viewers:
        subjects.append({"id": "viewers", "usernames": viewers})
        policies.append({"id": "viewers", "subjects": ["viewers"], "rules": ["fleet-watch", "fleet-deliver"]})
    if fleet_operators:
        subjects.append({"id": "fleet-operators", "usernames": fleet_operators})
        policies.append({"id": "fleet-operators", "subjects": ["fleet-operators"],
                         "rules": ["fleet-watch", "fleet-deliver", *(f"{v}-operator-out" for v in vs)]})
    return {"enabled": True, "default_permission": "deny", "rules": rules, "subjects": subjects,
            "policies": policies}


def fleet_router_config(access_control: Mapping[str, Any], *, dictionary_file: str,
                        listen: Sequence[str] | None = None, tls_dir: str | None = None) -> dict[str, Any]:
    """A whole router configuration: authenticating (``dictionary_file``, relative to the config
    file's folder for ``python -m deploy.router``) with ``access_control``. With ``tls_dir`` (the
    folder of ``ca.pem``, ``router.key`` and ``router.pem``, docs/security.md "TLS") it listens on
    TLS only (default ``tls/127.0.0.1:7448``), else on ``tcp/127.0.0.1:7447``."""
    transport: dict[str, Any] = {"auth": {"usrpwd": {"dictionary_file": dictionary_file}}}
    if tls_dir is not None:
        transport["link"] = {"tls": {"root_ca_certificate": f"{tls_dir}/ca.pem",
                                     "listen_private_key": f"{tls_dir}/router.key",
                                     "listen_certificate": f"{tls_dir}/router.pem"}}
    default = "tls/127.0.0.1:7448" if tls_dir is not None else "tcp/127.0.0.1:7447"
    return {
        "mode": "router",
        "listen": {"endpoints": list(listen) if listen else [default]},
        "scouting": {"multicast": {"enabled": False}, "gossip": {"enabled": True}},
        "timestamping": {"enabled": {"router": True, "peer": True, "client": False}},
        "transport": transport,
        "access_control": dict(access_control),
    }


def dumps(config: Mapping[str, Any], vehicles: Sequence[str]) -> str:
    """``config`` as the text of a json5 file (a header comment, one access-control rule,
    subject or policy per line)."""
    head = (f"// Zenoh router for the fleet {', '.join(vehicles)}: per-vehicle accounts and access "
            "control,\n// generated by python -m deploy.make_secrets (docs/security.md, \"A fleet\"). "
            "No secret in it.\n// Run: python -m deploy.router --config THIS_FILE\n")
    acl = dict(config["access_control"])
    rest = {k: v for k, v in config.items() if k != "access_control"}
    lines = [json.dumps(rest, indent=2)[: -len("\n}")] + ",", '  "access_control": {']
    for k, v in acl.items():
        if k in ("rules", "subjects", "policies"):
            lines += [f'    "{k}": [', *(f"      {json.dumps(item)}," for item in v), "    ],"]
        else:
            lines.append(f'    "{k}": {json.dumps(v)},')
    return head + "\n".join([*lines, "  },", "}"]) + "\n"
