#!/usr/bin/env python3
"""Uploads a file to roadtruth's tus endpoint with the tuspy client, cutting the connection
mid-PATCH (SIGKILL of the uploading process) when the stored offset passes each --cut fraction,
and resuming each time with a new client from the offset the server reports (HEAD). Then
uploads the same file once more, uninterrupted. Prints one JSON line with what happened.

The first client sends no checksum (the server keeps every byte of the broken request); the
later ones send `Upload-Checksum: sha256` per request (a broken request counts for nothing).

usage: tus_resume.py API_BASE TOKEN FILE [--cut 0.4 --cut 0.8] [--chunk-mib 256]
"""

import argparse
import hashlib
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
import urllib.request

# One tuspy client in its own process, so that killing it drops its connection mid-request.
CHILD = r"""
import hashlib, json, os, sys
from tusclient import client
from tusclient.uploader import Uploader

class Sha256Uploader(Uploader):
    CHECKSUM_ALGORITHM_PAIR = ("sha256", hashlib.sha256)

endpoint, token, path, url, chunk, checksum, url_file = sys.argv[1:8]
c = client.TusClient(endpoint, headers={"Authorization": "Bearer " + token})
options = dict(
    file_path=path,
    client=c,
    chunk_size=int(chunk),
    upload_checksum=checksum == "1",
    metadata={"filename": os.path.basename(path)},
)
if url != "-":
    options["url"] = url  # tuspy asks HEAD for the offset to resume at
u = Sha256Uploader(**options)
if url == "-":
    u.set_url(u.create_url())
    with open(url_file, "w") as f:
        f.write(u.url)
start = u.offset
u.upload()
print(json.dumps({
    "started_at": start,
    "offset": u.offset,
    "recording": u.request.response_headers.get("roadtruth-recording"),
}))
"""


def request(url, token, method="GET"):
    r = urllib.request.Request(url, method=method)
    r.add_header("Authorization", "Bearer " + token)
    r.add_header("Tus-Resumable", "1.0.0")
    return urllib.request.urlopen(r, timeout=600)


def stored_offset(url, token):
    """The JSON status's offset: what is stored now, without disturbing a running PATCH."""
    with request(url, token) as r:
        return json.load(r)["offset_bytes"]


def head_offset(url, token):
    """HEAD's offset (the server lets a request still writing stop and save first)."""
    with request(url, token, "HEAD") as r:
        return int(r.headers["Upload-Offset"])


def sha256_of(path):
    h = hashlib.sha256()
    with open(path, "rb") as f:
        while block := f.read(8 << 20):
            h.update(block)
    return h.hexdigest()


def child(args, url, checksum, url_file):
    return subprocess.Popen(
        [sys.executable, "-c", CHILD, args.api + "/uploads", args.token, args.file, url,
         str(args.chunk_mib << 20), "1" if checksum else "0", url_file],
        stdout=subprocess.PIPE,
    )


def upload(args, cuts):
    """One upload, cut at each fraction of `cuts`; returns its record."""
    length = os.path.getsize(args.file)
    url_file = tempfile.mktemp(prefix="tus-url-")
    url, events = "-", []
    started = time.monotonic()
    for i, cut in enumerate(cuts + [None]):
        p = child(args, url, checksum=i > 0, url_file=url_file)
        while url == "-":
            if p.poll() is not None:
                sys.exit(f"the tus client exited with {p.returncode} before creating the upload")
            if os.path.exists(url_file) and os.path.getsize(url_file) > 0:
                with open(url_file) as f:
                    url = f.read().strip()
            else:
                time.sleep(0.02)
        if cut is None:
            out, _ = p.communicate()
            if p.returncode != 0:
                sys.exit(f"the last tus client exited with {p.returncode}")
            done = json.loads(out)
            break
        seen = 0
        while seen < cut * length:
            if p.poll() is not None:
                sys.exit(f"the tus client ended (code {p.returncode}) before the cut at {cut}")
            seen = stored_offset(url, args.token)
            time.sleep(0.05)
        p.send_signal(signal.SIGKILL)
        p.wait()
        resumed = head_offset(url, args.token)
        events.append({"cut": cut, "seen": seen, "resumed_at": resumed,
                       "checksummed": i > 0})
    if os.path.exists(url_file):
        os.unlink(url_file)
    return {"url": url, "cuts": events, "done": done,
            "seconds": time.monotonic() - started}


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("api", help="the API base, e.g. http://127.0.0.1:8080/api/v1")
    parser.add_argument("token")
    parser.add_argument("file")
    parser.add_argument("--cut", type=float, action="append", default=[])
    parser.add_argument("--chunk-mib", type=int, default=256)
    args = parser.parse_args()
    t = time.monotonic()
    sha256 = sha256_of(args.file)
    hash_s = time.monotonic() - t
    first = upload(args, sorted(args.cut))
    with request(first["url"], args.token) as r:
        status = json.load(r)
    again = upload(args, [])
    print(json.dumps({
        "length": os.path.getsize(args.file),
        "sha256": sha256,
        "hash_seconds": hash_s,
        "first": first,
        "status": status,
        "again": again,
    }))


if __name__ == "__main__":
    main()
