#!/usr/bin/env python3
"""Wall time of one 4-candidate iteration against a server that answers one request at a time,
streaming against batch.

A chat-completions server on loopback (Python's single-threaded HTTPServer: one request at a
time, as a local llama.cpp-style server with one slot) answers with the recorded replies of
tests/llm-replies/cart-pole-0N.md, each after its delay. `sdkre evolve --proposer llm` runs the
same iteration twice, `[search] stream = false` then `true`, and the script prints both wall
times and the iteration's stage times.

    python3 host/benches/stream_wall.py [--sdkre target/release/sdkre] [--delays 13,40,22,31]
        [--train-steps 200000] [--jobs 2]
"""

import argparse
import http.server
import json
import os
import subprocess
import sys
import tempfile
import threading
import time

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def serve(replies, delays):
    state = {"next": 0}

    class Handler(http.server.BaseHTTPRequestHandler):
        def log_message(self, *args):
            pass

        def do_POST(self):
            n = int(self.headers.get("content-length", 0))
            self.rfile.read(n)
            k = state["next"] % len(replies)
            state["next"] += 1
            time.sleep(delays[k])
            body = json.dumps(
                {
                    "id": "x",
                    "object": "chat.completion",
                    "choices": [
                        {
                            "index": 0,
                            "message": {"role": "assistant", "content": replies[k]},
                            "finish_reason": "stop",
                        }
                    ],
                    "usage": {"prompt_tokens": 1000, "completion_tokens": 300},
                }
            ).encode()
            self.send_response(200)
            self.send_header("content-type", "application/json")
            self.send_header("content-length", str(len(body)))
            self.end_headers()
            self.wfile.write(body)

    server = http.server.HTTPServer(("127.0.0.1", 0), Handler)
    threading.Thread(target=server.serve_forever, daemon=True).start()
    return server, state


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--sdkre", default=os.path.join(ROOT, "target/release/sdkre"))
    ap.add_argument("--delays", default="13,40,22,31")
    ap.add_argument("--train-steps", default="200000")
    ap.add_argument("--jobs", default="2")
    a = ap.parse_args()
    delays = [float(d) for d in a.delays.split(",")]
    replies = [
        open(os.path.join(ROOT, f"tests/llm-replies/cart-pole-0{k}.md")).read()
        for k in range(len(delays))
    ]
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for stream in ("false", "true"):
            server, state = serve(replies, delays)
            cfg = os.path.join(tmp, f"run-{stream}.toml")
            with open(cfg, "w") as f:
                f.write(
                    f"[search]\nstream = {stream}\n[llm]\n"
                    f'base_url = "http://127.0.0.1:{server.server_port}/v1"\n'
                    'model = "m"\nuse_n = false\nconcurrency = 1\ntimeout_secs = 120\n'
                )
            out = os.path.join(tmp, f"run-{stream}")
            env = dict(os.environ, SDKRE_LLM_API_KEY="sk-bench")
            t = time.monotonic()
            subprocess.run(
                [a.sdkre, "evolve", "--task", "cart-pole", "--proposer", "llm",
                 "--config", cfg, "--iterations", "1", "--samples", str(len(delays)),
                 "--train-steps", a.train_steps, "--jobs", a.jobs, "--seed", "1",
                 "--out", out],
                check=True, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
            )
            wall = time.monotonic() - t
            server.shutdown()
            rec = json.load(open(os.path.join(out, "iter_01/record.json")))
            rows.append((stream, wall, rec["times"], rec["best_tps"], state["next"]))
    print(f"delays {delays} s (sum {sum(delays):.0f} s), {a.train_steps} env-steps per candidate, "
          f"{a.jobs} jobs")
    print("| stream | wall (s) | propose (s) | train, summed (s) | best TPS | requests |")
    print("|---|---:|---:|---:|---:|---:|")
    for stream, wall, times, best, n in rows:
        print(f"| {stream} | {wall:.1f} | {times['propose']:.1f} | {times['train']:.1f} "
              f"| {best:.2f} | {n} |")
    print(f"ratio batch/stream: {rows[0][1] / rows[1][1]:.2f}x")


if __name__ == "__main__":
    sys.exit(main())
