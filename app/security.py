"""The lab's door: who may talk to it, and what a request may look like before any route runs.

The lab listens on the user's machine while they browse the web, and every page they open can
send requests to localhost. One ASGI middleware (``LabGuard``) checks every HTTP request, in
this order, and answers a refused one with ``{"error": reason}``:

1. **Host** (400). The ``Host`` header must name the lab: ``127.0.0.1``, ``localhost`` or
   ``[::1]`` (or the address given to ``serve --host``, or a name given to ``--allow-host``),
   with the lab's own port. A page of another site that re-binds its DNS name to 127.0.0.1
   (DNS rebinding) sends its own name and is refused. A lab bound to every address
   (``--host 0.0.0.0``) is reached by names it cannot know, so it takes any Host; it always
   requires its token, which such a page cannot know either.
2. **Token** (403). A lab bound to anything but loopback requires a token (like Jupyter's):
   every ``/api`` request carries it as the ``X-Lab-Token`` header (or ``Authorization: token
   T``, or ``?token=T`` where a header cannot be set: the event stream, downloads). The page
   and its scripts are served without it: ``serve`` prints the page's address with
   ``?token=T``, and the page keeps the token for the tab (``sessionStorage``).
3. **Origin** (403). A request that changes state (POST, PUT, PATCH, DELETE) is carried out
   only if it comes from the lab's own origin: its ``Origin`` header is the lab's
   (``http://HOST:PORT`` as the request named it), or, without ``Origin``, its
   ``Sec-Fetch-Site`` is ``same-origin`` or ``none``. A request with neither header is not from
   a browser's page (curl, a script) and is taken, as Jupyter does.
4. **Content type** (415). A request with a body must send ``Content-Type: application/json``
   (the API's bodies and the genome files uploaded are JSON): the forms and ``text/plain``
   bodies another site can send without asking are refused.
5. **Size** (413) and **nesting** (400). A JSON body holds at most ``MAX_JSON_BYTES`` (an upload
   ``MAX_UPLOAD_BYTES``, checked by its route as it streams) and nests at most
   ``MAX_JSON_DEPTH`` levels, so no request reaches the JSON parser that could exhaust it; one
   that Python's parser refuses for a reason of its own (an integer of more than 4300 digits)
   is answered like any other body that is not JSON (422).

Every answer of the lab (a refusal included) says that no other page may frame it
(``X-Frame-Options: DENY``, ``Content-Security-Policy: frame-ancestors 'none'``): inside another
site's invisible frame the page's own requests would carry the lab's Origin and pass check 3,
and the page acts on a shared link's query as it loads (and on any click the framing page tricks
out of the user). It also sends ``X-Content-Type-Options: nosniff`` and ``Referrer-Policy:
no-referrer`` (the page's address may hold its token; the scene's frame is another origin).

What the token does not cover: the 3-D scene (viser) listens on its own port and shows the
maze and the robot; it takes no command that changes the lab, and anyone who can reach that
port can watch it (``serve`` says so when the lab is not on loopback).
"""

from __future__ import annotations

import ipaddress
import json
import secrets
from dataclasses import dataclass, field

from engine.genome_file import MAX_FILE_BYTES, json_depth

LOOPBACK_NAMES = ("127.0.0.1", "localhost", "::1")
WILDCARD_HOSTS = ("0.0.0.0", "::", "")
STATE_CHANGING = frozenset({"POST", "PUT", "PATCH", "DELETE"})
SAME_ORIGIN_FETCH_SITES = ("same-origin", "none")
MAX_JSON_BYTES = 1_000_000  # a request body of the API (an upload: MAX_UPLOAD_BYTES)
MAX_UPLOAD_BYTES = MAX_FILE_BYTES
MAX_JSON_DEPTH = 16  # nesting of a request body (the API's deepest body nests 4 levels)
UPLOAD_PATH = "/api/library"
TOKEN_HEADER = "X-Lab-Token"
# served without the token: the page, its scripts, plotly and the API's description (they hold
# no data of the lab; /docs then sends the token its *Authorize* button was given)
OPEN_PATHS = ("/", "/favicon.ico", "/docs", "/docs/oauth2-redirect", "/redoc", "/openapi.json")
OPEN_PREFIXES = ("/static/", "/vendor/")
# sent with every answer (see the module docstring); a route's own value of one is kept
RESPONSE_HEADERS = ((b"x-frame-options", b"DENY"),
                    (b"content-security-policy", b"frame-ancestors 'none'"),
                    (b"x-content-type-options", b"nosniff"),
                    (b"referrer-policy", b"no-referrer"))


def is_loopback(host: str) -> bool:
    """Whether ``host`` (an address or ``localhost``) is this machine's loopback only."""
    h = host.strip("[]").lower()
    if h == "localhost":
        return True
    try:
        return ipaddress.ip_address(h).is_loopback
    except ValueError:
        return False


def new_token() -> str:
    """A fresh random token (URL-safe, 32 bytes of randomness)."""
    return secrets.token_urlsafe(32)


@dataclass(frozen=True)
class DoorPolicy:
    """What the door lets in: the host names the lab answers to and the token it requires.

    ``any_host``: a lab bound to every address takes any Host (its token protects it).
    """

    host_names: frozenset = field(default_factory=lambda: frozenset(LOOPBACK_NAMES))
    any_host: bool = False
    token: str | None = None

    @classmethod
    def for_host(cls, host: str, token: str | None = None,
                 allow_hosts: tuple = ()) -> "DoorPolicy":
        """The policy of a lab bound to ``host``: the loopback names, ``host`` itself and
        ``allow_hosts``; a lab not on loopback must have a token (``ValueError``)."""
        names = {n.lower() for n in LOOPBACK_NAMES}
        names |= {h.strip("[]").lower() for h in (host, *allow_hosts) if h}
        if not is_loopback(host) and not token:
            raise ValueError(f"a lab bound to {host!r} (not loopback) requires a token")
        return cls(frozenset(names), any_host=host in WILDCARD_HOSTS, token=token or None)


class Refusal(Exception):
    """A request the door refuses: its status and reason."""

    def __init__(self, status: int, message: str):
        super().__init__(message)
        self.status, self.message = status, message


def split_host(value: str) -> tuple[str, int | None]:
    """(name, port) of a Host header (``name``, ``name:port``, ``[v6]``, ``[v6]:port``);
    ``Refusal`` (400) if it is not one."""
    v = value.strip()
    if v.startswith("["):
        end = v.find("]")
        if end < 0:
            raise Refusal(400, f"Host header {value[:100]!r} is malformed")
        name, rest = v[1:end], v[end + 1:]
        if rest and not rest.startswith(":"):
            raise Refusal(400, f"Host header {value[:100]!r} is malformed")
        port_text = rest[1:] if rest else None
    elif v.count(":") == 1:
        name, port_text = v.split(":")
    elif ":" in v:
        raise Refusal(400, f"Host header {value[:100]!r} is malformed (an IPv6 address goes "
                           "in brackets)")
    else:
        name, port_text = v, None
    if port_text is None:
        return name.lower(), None
    if not port_text.isdigit() or not 0 < int(port_text) < 65536:
        raise Refusal(400, f"Host header {value[:100]!r} has a malformed port")
    return name.lower(), int(port_text)


def _headers(scope) -> dict[str, str]:
    out: dict[str, str] = {}
    for k, v in scope.get("headers", ()):
        out.setdefault(k.decode("latin-1").lower(), v.decode("latin-1"))
    return out


def _media_type(value: str) -> str:
    return value.split(";", 1)[0].strip().lower()


def _query_token(scope) -> str | None:
    from urllib.parse import parse_qs

    qs = scope.get("query_string", b"").decode("latin-1")
    values = parse_qs(qs).get("token")
    return values[0] if values else None


def _with_headers(send):
    """``send`` that adds ``RESPONSE_HEADERS`` to the start of the answer."""
    async def sending(message):
        if message["type"] == "http.response.start":
            headers = list(message.get("headers", ()))
            have = {k.lower() for k, _ in headers}
            headers += [(k, v) for k, v in RESPONSE_HEADERS if k not in have]
            message = {**message, "headers": headers}
        await send(message)
    return sending


class LabGuard:
    """ASGI middleware: every HTTP request passes the door (see the module) or is answered
    with the refusal's status and reason; nothing behind it runs."""

    def __init__(self, app, policy: DoorPolicy):
        self.app, self.policy = app, policy

    async def __call__(self, scope, receive, send):
        """Check an HTTP request at the door, then hand it (its body replayed) to the app."""
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        send = _with_headers(send)
        try:
            headers = _headers(scope)
            host = self._check_host(scope, headers)
            self._check_token(scope, headers)
            method = scope.get("method", "GET").upper()
            if method in STATE_CHANGING:
                self._check_origin(scope, headers, host)
            body = None
            if self._has_body(headers):
                self._check_content_type(scope, headers)
                body = await self._read_json_body(scope, headers, receive)
        except Refusal as r:
            await self._refuse(send, r)
            return
        if body is None:
            await self.app(scope, receive, send)
            return
        sent = False

        async def replay():
            nonlocal sent
            if not sent:
                sent = True
                return {"type": "http.request", "body": body, "more_body": False}
            return await receive()

        await self.app(scope, replay, send)

    # --- the checks ------------------------------------------------------------------------
    def _check_host(self, scope, headers) -> str:
        value = headers.get("host")
        if not value:
            raise Refusal(400, "the request has no Host header; the lab answers requests "
                               "to its own address only")
        name, port = split_host(value)
        if self.policy.any_host:
            return value
        if name not in self.policy.host_names:
            known = ", ".join(sorted(self.policy.host_names))
            raise Refusal(400, f"Host {value[:100]!r} is not this lab (it answers to {known}); "
                               "refused (a page of another site, re-bound to this machine?)")
        server = scope.get("server")
        own_port = server[1] if server and len(server) > 1 and server[1] else None
        default = 443 if scope.get("scheme") == "https" else 80
        if own_port is not None and (port or default) != own_port:
            raise Refusal(400, f"Host {value[:100]!r} names another port than this lab's "
                               f"({own_port})")
        return value

    def _check_token(self, scope, headers) -> None:
        token = self.policy.token
        if token is None:
            return
        path = scope.get("path", "")
        if path in OPEN_PATHS or path.startswith(OPEN_PREFIXES):
            return
        given = headers.get(TOKEN_HEADER.lower())
        if given is None:
            auth = headers.get("authorization", "")
            if auth.lower().startswith("token "):
                given = auth[6:].strip()
        if given is None:
            given = _query_token(scope)
        if given is None or not secrets.compare_digest(given.encode(), token.encode()):
            what = "a wrong token" if given is not None else "no token"
            raise Refusal(403, f"this lab requires its token and the request has {what}: "
                               "open the address ctrnn-lab serve printed (…/?token=…), or send "
                               "the token in an X-Lab-Token header")

    def _check_origin(self, scope, headers, host: str) -> None:
        origin = headers.get("origin")
        site = headers.get("sec-fetch-site")
        if origin is not None:
            own = f"{scope.get('scheme', 'http')}://{host}".lower()
            if origin.lower() != own:
                raise Refusal(403, f"refused: a {scope.get('method')} from another origin "
                                   f"({origin[:100]}); the lab takes changes only from its "
                                   f"own page ({own})")
        if site is not None and site.lower() not in SAME_ORIGIN_FETCH_SITES:
            raise Refusal(403, f"refused: a {scope.get('method')} from another site "
                               f"(Sec-Fetch-Site: {site[:40]}); the lab takes changes only "
                               "from its own page")

    @staticmethod
    def _has_body(headers) -> bool:
        """Whether the request brings a body. Both framings at once are refused: the HTTP
        parser reads a chunked body whatever Content-Length says, so a "Content-Length: 0"
        beside it passed a body unread by the door (its size and nesting limits)."""
        chunked = "transfer-encoding" in headers
        length = headers.get("content-length")
        if chunked and length is not None:
            raise Refusal(400, "a request has Content-Length or Transfer-Encoding, not both")
        if length is not None:
            return not (length.strip().isdigit() and int(length) == 0)
        return chunked

    @staticmethod
    def _check_content_type(scope, headers) -> None:
        kind = _media_type(headers.get("content-type", ""))
        if kind != "application/json":
            shown = kind or "none"
            raise Refusal(415, f"the body's content type is {shown[:80]}; the lab takes JSON "
                               "only: send Content-Type: application/json")

    async def _read_json_body(self, scope, headers, receive) -> bytes | None:
        """The body of an API request, read (at most ``MAX_JSON_BYTES``) and checked for
        nesting; None for an upload (its route streams it against its own limit)."""
        is_upload = scope.get("path") == UPLOAD_PATH and scope.get("method") == "POST"
        limit = MAX_UPLOAD_BYTES if is_upload else MAX_JSON_BYTES
        length = headers.get("content-length")
        if length is not None and length.strip().isdigit() and int(length) > limit:
            raise Refusal(413, f"the body is {int(length)} bytes, more than the {limit} "
                               "a request may hold")
        if is_upload:
            return None
        chunks, size = [], 0
        while True:
            message = await receive()
            if message["type"] != "http.request":
                break
            chunk = message.get("body", b"")
            size += len(chunk)
            if size > limit:
                raise Refusal(413, f"the body is more than the {limit} bytes a request may "
                                   "hold")
            chunks.append(chunk)
            if not message.get("more_body", False):
                break
        body = b"".join(chunks)
        depth = json_depth(body)
        if depth > MAX_JSON_DEPTH:
            raise Refusal(400, f"the body nests {depth} levels deep; a request nests at most "
                               f"{MAX_JSON_DEPTH}")
        try:
            json.loads(body)
        except json.JSONDecodeError:
            pass  # the route's parser says where (422, "the body is not valid JSON (...)")
        except (ValueError, RecursionError):  # an integer of more than 4300 digits
            raise Refusal(422, "body: the body is not valid JSON (it holds a number too long "
                               "to read)") from None
        return body

    @staticmethod
    async def _refuse(send, refusal: Refusal) -> None:
        body = json.dumps({"error": refusal.message}).encode()
        await send({"type": "http.response.start", "status": refusal.status,
                    "headers": [(b"content-type", b"application/json"),
                                (b"content-length", str(len(body)).encode())]})
        await send({"type": "http.response.body", "body": body})
