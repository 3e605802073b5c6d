"""``hnerf users``: the platform's accounts -- add one, list them, change a role or a password, make
an API token, remove one.

The password is asked for on the terminal (twice), or read from the first line of standard input
with ``--password-stdin`` (scripts). Works on the data dir while the server runs: the server reads
the accounts from its database on every request, so a new account can log in at once, and a removed one (or the other
logins of one whose password was set) is refused at its next request. The refusals are the
server's own (``Accounts``): the last admin is never demoted or removed, nor the only owner of a
project removed.
"""

from __future__ import annotations

import getpass
import sys

from heritage_nerf.cli.errors import UsageError


def register(sub) -> None:
    p = sub.add_parser("users", help="platform accounts: add, list, role, password, token, remove",
                       description="Manage the accounts of the platform (hnerf serve): once one exists, "
                                   "anonymous visitors see only published projects.")
    p.add_argument("--data-dir", default="./heritage-data", help="the platform's data dir (default ./heritage-data)")
    ops = p.add_subparsers(dest="op", metavar="OP", required=True)
    add = ops.add_parser("add", help="add an account (asks for its password)")
    add.add_argument("name")
    add.add_argument("--role", default="editor", choices=["admin", "editor", "viewer"],
                     help="admin: everything; editor: creates projects; viewer: opens what it is given "
                          "(default editor)")
    add.add_argument("--password-stdin", action="store_true", help="read the password from standard input")
    ops.add_parser("list", help="list the accounts")
    role = ops.add_parser("role", help="change an account's role")
    role.add_argument("name")
    role.add_argument("role", choices=["admin", "editor", "viewer"])
    pw = ops.add_parser("password", help="set an account's password (asks for it; its logins end)")
    pw.add_argument("name")
    pw.add_argument("--password-stdin", action="store_true", help="read the password from standard input")
    tok = ops.add_parser("token", help="print a new API token of an account (the previous one stops working)")
    tok.add_argument("name")
    rm = ops.add_parser("remove", help="remove an account with its logins, API token and project roles")
    rm.add_argument("name")
    p.set_defaults(func=run)


def _password(from_stdin: bool) -> str:
    if from_stdin:
        return sys.stdin.readline().rstrip("\r\n")
    first = getpass.getpass("password: ")
    if getpass.getpass("again: ") != first:
        raise UsageError("the two passwords differ: run the command again")
    return first


def run(args) -> int:
    from heritage_nerf.server.accounts import AccountError, Accounts
    from heritage_nerf.server.storage import Store, StoreError

    try:
        acc = Accounts(Store(args.data_dir))
    except StoreError as e:
        raise UsageError(str(e)) from None
    if args.op == "list":
        for u in acc.users():
            print(f"{u['name']}\t{u['role']}")
        return 0
    if args.op == "add":
        try:
            u = acc.add(args.name, _password(args.password_stdin), args.role)
        except AccountError as e:
            raise UsageError(str(e)) from None
        print(f"account {u['name']} ({u['role']}) added: log in at /login")
        return 0
    user = acc.by_name(args.name)
    if user is None:
        raise UsageError(f"no account {args.name!r}: 'hnerf users list' shows them")
    try:
        if args.op == "role":
            acc.set_role(user["id"], args.role)
            print(f"account {user['name']} is now {args.role}")
        elif args.op == "password":
            acc.set_password(user["id"], _password(args.password_stdin))
            # a reset is for a forgotten or leaked password: every login made with the old one ends
            n = acc.end_sessions(user["id"])
            print(f"password of account {user['name']} changed; {n} login{'' if n == 1 else 's'} ended")
        elif args.op == "remove":
            acc.remove(user["id"])
            print(f"account {user['name']} removed, with its logins, API token and project roles")
        else:
            print(acc.new_api_token(user["id"]))
    except AccountError as e:  # AccountConflict too: the last admin, a project's only owner
        raise UsageError(str(e)) from None
    return 0
