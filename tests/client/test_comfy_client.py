"""flashtex.client.http against a small stand-in server (http.server on 127.0.0.1), not ComfyUI.

The stand-in answers each (method, path) with the replies a test scripts, in order (the last one
repeats), and records every request, so the tests check both what the client sends and what it
makes of each reply.
"""

from __future__ import annotations

import json
import socket
import threading
import time
import urllib.parse
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer

import pytest

from flashtex.client.http import (
    START_HINT,
    ComfyClient,
    ComfyError,
    ExecutionFailed,
    PromptRejected,
    PromptTimeout,
    ServerUnreachable,
)


class Reply:
    """One scripted answer: a status, a body (JSON unless bytes), a delay before answering,
    ``missing`` bytes the Content-Length promises but the server never sends (a broken-off reply)
    and a ``stall`` after the first half of the body (a server that stops mid-reply)."""

    def __init__(self, body=None, status=200, delay=0.0, missing=0, stall=0.0) -> None:
        self.body, self.status, self.delay, self.missing, self.stall = body, status, delay, missing, stall


class StandIn:
    def __init__(self) -> None:
        self.replies: dict[tuple[str, str], list[Reply]] = {}
        self.requests: list[dict] = []
        stand_in = self

        class Handler(BaseHTTPRequestHandler):
            def log_message(self, *args) -> None:  # keep the test output clean
                pass

            def answer(self) -> None:
                url = urllib.parse.urlsplit(self.path)
                body = self.rfile.read(int(self.headers.get("Content-Length") or 0))
                stand_in.requests.append(
                    {
                        "method": self.command,
                        "path": urllib.parse.unquote(url.path),
                        "raw_path": url.path,
                        "query": dict(urllib.parse.parse_qsl(url.query)),
                        "headers": dict(self.headers),
                        "body": body,
                    }
                )
                queue = stand_in.replies.get((self.command, urllib.parse.unquote(url.path)))
                reply = (queue.pop(0) if len(queue) > 1 else queue[0]) if queue else Reply({}, 404)
                time.sleep(reply.delay)
                data = reply.body if isinstance(reply.body, bytes) else json.dumps(reply.body).encode()
                try:
                    self.send_response(reply.status)
                    self.send_header("Content-Length", str(len(data) + reply.missing))
                    self.end_headers()
                    self.wfile.write(data[: len(data) // 2])
                    self.wfile.flush()
                    time.sleep(reply.stall)
                    self.wfile.write(data[len(data) // 2 :])
                except OSError:  # the client gave up (timeout tests)
                    pass

            do_GET = do_POST = answer

        self.server = ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        self.url = f"http://127.0.0.1:{self.server.server_address[1]}"
        self.thread = threading.Thread(target=self.server.serve_forever, args=(0.01,), daemon=True)

    def script(self, method: str, path: str, *replies: Reply) -> None:
        self.replies[(method, path)] = list(replies)

    def sent(self, method: str, path: str) -> list[dict]:
        return [r for r in self.requests if r["method"] == method and r["path"] == path]


@pytest.fixture
def server():
    s = StandIn()
    s.thread.start()
    yield s
    s.server.shutdown()
    s.server.server_close()


@pytest.fixture
def client(server) -> ComfyClient:
    return ComfyClient(server.url, request_timeout=5.0)


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


# -- addresses -----------------------------------------------------------------------------------


def test_addresses_are_normalised():
    assert ComfyClient("127.0.0.1:8188/").url == "http://127.0.0.1:8188"
    assert ComfyClient("  https://example.org:9000//  ").url == "https://example.org:9000"
    assert repr(ComfyClient()) == "ComfyClient('http://127.0.0.1:8188')"


@pytest.mark.parametrize("url", ["ftp://127.0.0.1:8188", "http:///prompt", "file:///tmp/x"])
def test_a_non_http_address_is_refused(url):
    with pytest.raises(ValueError, match="is not a server address; give one like http://127.0.0.1:8188"):
        ComfyClient(url)


def test_loopback_ignores_a_proxy_from_the_environment(server, monkeypatch):
    # A proxy nobody listens on: taking it would fail the request.
    monkeypatch.setenv("http_proxy", f"http://127.0.0.1:{free_port()}")
    monkeypatch.setenv("no_proxy", "")
    server.script("GET", "/prompt", Reply({"exec_info": {"queue_remaining": 0}}))
    assert ComfyClient(server.url).queue_depth() == 0


# -- queueing a prompt ---------------------------------------------------------------------------


def test_queue_posts_the_graph_and_returns_the_prompt_id(server, client):
    server.script("POST", "/prompt", Reply({"prompt_id": "abc", "number": 3, "node_errors": {}}))
    graph = {"1": {"class_type": "PrimitiveInt", "inputs": {"value": 5}}}
    assert client.queue(graph, client_id="me") == "abc"
    (req,) = server.sent("POST", "/prompt")
    assert req["headers"]["Content-Type"] == "application/json"
    assert json.loads(req["body"]) == {"prompt": graph, "client_id": "me"}
    client.queue(graph)  # without a client id one is made up
    assert len(json.loads(server.sent("POST", "/prompt")[1]["body"])["client_id"]) == 32


def test_a_refused_prompt_reports_the_error_and_every_node(server, client):
    error = {"type": "prompt_outputs_failed_validation", "message": "Prompt outputs failed validation"}
    node_errors = {
        "12": {
            "class_type": "KSampler",
            "errors": [{"message": "Required input is missing", "details": "model"}],
        },
        "3": {"class_type": "VAELoader", "errors": [{"message": "Value not in list"}]},
    }
    server.script("POST", "/prompt", Reply({"error": error, "node_errors": node_errors}, status=400))
    with pytest.raises(PromptRejected) as info:
        client.queue({})
    assert str(info.value) == (
        "ComfyUI refused the workflow: Prompt outputs failed validation; "
        "node 3 (VAELoader): Value not in list; node 12 (KSampler): Required input is missing [model]"
    )
    assert info.value.status == 400 and info.value.node_errors == node_errors
    assert isinstance(info.value, ComfyError)


def test_a_refusal_without_json_keeps_the_servers_text(server, client):
    server.script("POST", "/prompt", Reply(b"Internal Server Error: boom", status=500))
    with pytest.raises(PromptRejected, match="refused the workflow: Internal Server Error: boom") as info:
        client.queue({})
    assert info.value.status == 500


def test_node_errors_on_a_queued_prompt_cancel_it(server, client):
    node_errors = {"5": {"class_type": "SaveImage", "errors": [{"message": "bad"}]}}
    server.script("POST", "/prompt", Reply({"prompt_id": "p1", "node_errors": node_errors}))
    server.script("POST", "/queue", Reply({}))
    server.script("POST", "/interrupt", Reply({}))
    with pytest.raises(PromptRejected, match=r"node 5 \(SaveImage\): bad"):
        client.queue({})
    assert json.loads(server.sent("POST", "/queue")[0]["body"]) == {"delete": ["p1"]}
    assert json.loads(server.sent("POST", "/interrupt")[0]["body"]) == {"prompt_id": "p1"}
    # allow_partial keeps it queued.
    assert client.queue({}, allow_partial=True) == "p1"
    assert len(server.sent("POST", "/queue")) == 1


def test_a_reply_without_prompt_id_is_an_error(server, client):
    server.script("POST", "/prompt", Reply({"number": 1}))
    with pytest.raises(ComfyError, match=r"POST http://127.0.0.1:\d+/prompt: no prompt_id in the reply"):
        client.queue({})


# -- reading replies ---------------------------------------------------------------------------


def test_queue_depth_and_its_missing_field(server, client):
    server.script("GET", "/prompt", Reply({"exec_info": {"queue_remaining": 4}}), Reply({"exec_info": {}}))
    assert client.queue_depth() == 4
    with pytest.raises(ComfyError, match="no exec_info.queue_remaining in {'exec_info': {}}"):
        client.queue_depth()


def test_object_info_for_all_or_one_class(server, client):
    server.script("GET", "/object_info", Reply({"A": {}, "B": {}}))
    server.script("GET", "/object_info/My Node", Reply({"My Node": {"input": {}}}))
    assert client.object_info() == {"A": {}, "B": {}}
    assert client.object_info("My Node") == {"My Node": {"input": {}}}
    assert server.sent("GET", "/object_info/My Node")[0]["raw_path"] == "/object_info/My%20Node"


def test_an_http_error_status_carries_the_body(server, client):
    server.script("GET", "/object_info", Reply(b"no such thing here", status=503))
    with pytest.raises(
        ComfyError, match=r"GET http://127.0.0.1:\d+/object_info: HTTP 503: no such thing here"
    ):
        client.object_info()


def test_a_reply_that_is_not_json(server, client):
    server.script("GET", "/object_info", Reply(b"<html>a web page</html>"))
    with pytest.raises(ComfyError, match=r"the reply is not JSON \(is this ComfyUI\?\)"):
        client.object_info()


def test_history_is_none_until_the_prompt_has_an_entry(server, client):
    server.script("GET", "/history/p1", Reply({}), Reply({"p1": {"outputs": {}}}))
    assert client.history("p1") is None
    assert client.history("p1") == {"outputs": {}}


def test_pending_reads_the_queue(server, client):
    server.script("GET", "/queue", Reply({"queue_running": [[0, "run"]], "queue_pending": [[1, "wait", {}]]}))
    assert client.pending("wait") and not client.pending("run") and not client.pending("other")


# -- unreachable servers and timeouts ----------------------------------------------------------


def test_nothing_listening_is_server_unreachable_with_the_start_hint():
    url = f"http://127.0.0.1:{free_port()}"
    with pytest.raises(ServerUnreachable) as info:
        ComfyClient(url, request_timeout=2.0).queue_depth()
    assert str(info.value).startswith(f"no ComfyUI answers at {url} (")
    assert str(info.value).endswith(START_HINT)
    assert info.value.url == url and "refused" in info.value.reason.lower()


def test_a_slow_reply_times_out_as_server_unreachable(server):
    server.script("GET", "/object_info", Reply({}, delay=1.0))
    # Had the client waited at the server's pace, the reply ({}) would have come and nothing
    # would be raised: the error itself shows it gave up at its own limit.
    with pytest.raises(ServerUnreachable, match="timed out"):
        ComfyClient(server.url, request_timeout=0.2).object_info()


# -- waiting for a prompt ----------------------------------------------------------------------


def entry(status_str: str, messages=(), completed: bool = True) -> dict:
    return {
        "outputs": {"9": {"images": [{"filename": "a.png"}]}},
        "status": {"status_str": status_str, "completed": completed, "messages": list(messages)},
    }


def test_wait_polls_history_until_success(server, client):
    server.script("GET", "/queue", Reply({"queue_pending": []}))
    server.script("GET", "/history/p1", Reply({}), Reply({}), Reply({"p1": entry("success")}))
    lines = []
    got = client.wait("p1", timeout=10, poll=0.01, on_status=lines.append)
    assert got == entry("success")
    assert len(server.sent("GET", "/history/p1")) == 3
    assert len(lines) == 1 and lines[0].startswith("running (waited 0 s in the queue)")


def test_wait_reports_the_nodes_exception(server, client):
    failure = {
        "node_id": "7",
        "node_type": "FlashTexBakeUV",
        "exception_type": "torch.OutOfMemoryError",
        "exception_message": "CUDA out of memory\n",
    }
    messages = [["execution_start", {}], ["execution_error", failure]]
    server.script("GET", "/queue", Reply({"queue_pending": []}))
    server.script("GET", "/history/p1", Reply({"p1": entry("error", messages)}))
    with pytest.raises(ExecutionFailed) as info:
        client.wait("p1", timeout=10, poll=0.01)
    assert str(info.value) == "node 7 (FlashTexBakeUV): torch.OutOfMemoryError: CUDA out of memory"
    assert info.value.prompt_id == "p1" and info.value.details == failure


def test_wait_reports_an_interrupt(server, client):
    messages = [["execution_interrupted", {"node_id": "4", "node_type": "FlashTexSDSOptimize"}]]
    server.script("GET", "/queue", Reply({"queue_pending": []}))
    server.script("GET", "/history/p1", Reply({"p1": entry("error", messages)}))
    with pytest.raises(ExecutionFailed, match=r"^node 4 \(FlashTexSDSOptimize\): interrupted$"):
        client.wait("p1", timeout=10, poll=0.01)


def test_wait_times_out_once_running_but_not_while_queued(server, client):
    # Queued for 3 polls (longer than the timeout), then running for ever.
    pending = Reply({"queue_pending": [[1, "p1", {}]]})
    server.script("GET", "/queue", pending, pending, pending, Reply({"queue_pending": []}))
    server.script("GET", "/history/p1", Reply({}))
    t = time.monotonic()
    with pytest.raises(
        PromptTimeout, match=r"prompt p1 on http://127.0.0.1:\d+ did not finish in 0 s"
    ) as info:
        client.wait("p1", timeout=0.3, poll=0.15)
    waited = time.monotonic() - t
    assert isinstance(info.value, TimeoutError) and isinstance(info.value, ComfyError)
    assert waited >= 0.3 + 0.3  # the queued 0.3+ s did not count (a lower bound: load cannot fail it)
    assert len(server.sent("GET", "/queue")) == 4  # the queue is not asked again once it runs


def test_an_unfinished_success_is_waited_for(server, client):
    server.script("GET", "/queue", Reply({"queue_pending": []}))
    server.script(
        "GET",
        "/history/p1",
        Reply({"p1": entry("success", completed=False)}),
        Reply({"p1": entry("success")}),
    )
    assert client.wait("p1", timeout=10, poll=0.01)["status"]["completed"] is True
    assert len(server.sent("GET", "/history/p1")) == 2


# -- files ---------------------------------------------------------------------------------------


def test_upload_sends_multipart_and_returns_the_name_nodes_use(server, client, tmp_path):
    f = tmp_path / "ball.glb"
    f.write_bytes(b"glTF\x02\x00binary")
    server.script(
        "POST",
        "/upload/image",
        Reply({"name": "ball.glb", "subfolder": "", "type": "input"}),
        Reply({"name": "ball (1).glb", "subfolder": "meshes/", "type": "input"}),
        Reply({"oops": 1}),
    )
    assert client.upload_file(f) == "ball.glb"
    (req,) = server.sent("POST", "/upload/image")
    assert req["headers"]["Content-Type"].startswith("multipart/form-data; boundary=----flashtex")
    assert b'name="image"; filename="ball.glb"' in req["body"] and b"glTF\x02\x00binary" in req["body"]
    assert b'name="overwrite"\r\n\r\ntrue' in req["body"]
    assert client.upload_file(f, subfolder="meshes", overwrite=False) == "meshes/ball (1).glb"
    assert b'name="overwrite"\r\n\r\nfalse' in server.sent("POST", "/upload/image")[1]["body"]
    with pytest.raises(ComfyError, match=r"upload of ball.glb to .*: unexpected reply \{'oops': 1\}"):
        client.upload_file(f)


def test_download_writes_the_file_and_names_a_missing_one(server, client, tmp_path):
    server.script("GET", "/view", Reply(b"\x00glb bytes" * 1000), Reply(b"not found", status=404))
    got = client.download("out.glb", subfolder="flashtex", dest=tmp_path)
    assert got == tmp_path / "out.glb" and got.read_bytes() == b"\x00glb bytes" * 1000
    (req,) = server.sent("GET", "/view")
    assert req["query"] == {"filename": "out.glb", "subfolder": "flashtex", "type": "output"}
    with pytest.raises(ComfyError, match=r"download of flashtex/gone.glb \(output\) from .*: HTTP 404"):
        client.download("gone.glb", subfolder="flashtex", dest=tmp_path / "new" / "gone.glb")
    assert sorted(p.name for p in tmp_path.rglob("*") if p.is_file()) == ["out.glb"]


def test_a_download_that_breaks_off_leaves_no_file(server, client, tmp_path):
    (tmp_path / "out.glb").write_bytes(b"the old file")
    server.script("GET", "/view", Reply(b"half a file", missing=1000))
    try:
        with pytest.raises(ServerUnreachable, match=r"download of out.glb \(output\) from .* broke off"):
            client.download("out.glb", dest=tmp_path)
    finally:
        # The old file is kept whole, and no part file is left beside it.
        assert [p.name for p in tmp_path.iterdir()] == ["out.glb"]
        assert (tmp_path / "out.glb").read_bytes() == b"the old file"


def test_a_download_that_stalls_times_out_and_leaves_no_part_file(server, tmp_path):
    (tmp_path / "out.glb").write_bytes(b"the old file")
    server.script("GET", "/view", Reply(b"glb bytes" * 100, stall=1.0))
    with pytest.raises(
        ServerUnreachable, match=r"download of out.glb \(output\) from .* broke off: timed out"
    ):
        ComfyClient(server.url, request_timeout=0.2).download("out.glb", dest=tmp_path)
    assert [p.name for p in tmp_path.iterdir()] == ["out.glb"]
    assert (tmp_path / "out.glb").read_bytes() == b"the old file"
