"""``arena agent``: play an agent of the registry in a seat of a match over the network."""

from __future__ import annotations

import argparse
import asyncio
import sys

from agents.client import ClientError, play_remote, settle_heap
from arena_cli.commands.common import add_loop_option, agent_for, loop_factory, write_json
from arena_cli.commands.templates_option import (
    add_templates_option,
    striker_with,
    templates_from,
    templates_used,
)
from arena_cli.errors import UsageError
from arena_core.types import Role


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser("agent", help="play an agent in a match seat over the websocket")
    p.add_argument("--agent", required=True, help="agent name, e.g. hag, feint, bis")
    p.add_argument("--role", required=True, choices=["striker", "keeper"])
    p.add_argument(
        "--url",
        required=True,
        help="the match: ws://HOST:PORT/ws/matches/ID or http://HOST:PORT/api/matches/ID",
    )
    p.add_argument("--token", help="seat token (default: claim the open seat over REST)")
    p.add_argument("--json", metavar="PATH", help="write the results as JSON to PATH ('-': stdout)")
    p.add_argument("--verbose", action="store_true", help="print outcomes and server errors")
    add_loop_option(p)
    add_templates_option(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    role = Role(args.role)
    templates = templates_from(args.templates)
    if templates is None:
        agent = agent_for(args.agent, role)
    else:
        if role is not Role.STRIKER:
            raise UsageError("--templates is for the BIS striker (--role striker)")
        agent = striker_with(args.agent, templates)
    used = templates_used(args.agent, templates)
    if "/matches/" not in args.url:
        raise UsageError(f"--url must name a match (.../matches/ID): {args.url}")
    settle_heap()
    try:
        with asyncio.Runner(loop_factory=loop_factory(args.loop)) as runner:
            result = runner.run(play_remote(agent, args.url, role, args.token, args.verbose))
    except ClientError as e:
        raise UsageError(str(e)) from None
    except OSError as e:
        raise UsageError(f"cannot reach {args.url}: {e}") from None
    goals = sum(r["outcome"] == "goal" for r in result.results)
    out = sys.stderr if args.json == "-" else sys.stdout  # with --json -, stdout is the JSON
    for r in result.results:
        print(
            f"trial {r['index']:3d}  {r['outcome']:7s}  duration {r['duration_s']:6.2f}s", file=out
        )
    with_templates = "" if used is None else f" (templates {used['file']} {used['sha256']})"
    print(
        f"{args.agent} as {role.value}{with_templates}: {len(result.results)} trials, "
        f"{goals} goals; match ended: {result.end_reason}",
        file=out,
    )
    if args.json:
        write_json(
            args.json,
            {
                "agent": args.agent,
                "role": role.value,
                "templates": used,
                "trials": result.results,
                "goals": goals,
                "end_reason": result.end_reason,
                "reconnects": result.reconnects,
                "errors": result.errors,
            },
        )
    return 0
