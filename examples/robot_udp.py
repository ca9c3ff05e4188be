"""A robot program that listens for dmt22's decisions as UDP datagrams and acts on the label.

    dmt22 live model.onnx --udp 8991 --publish udp://127.0.0.1:9870
    python examples/robot_udp.py 9870

Needs only the standard library: each datagram is one dmt22.decision/1 JSON message.
"""

import json
import socket
import sys

SLOW_WHEN = {"PickUp", "Place", "Screw"}  # the person's hands are in the shared workspace

with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
    sock.bind(("0.0.0.0", int(sys.argv[1]) if len(sys.argv) > 1 else 9870))
    last = -1
    while True:
        msg = json.loads(sock.recv(65536))
        if msg["seq"] != last + 1:
            print(f"lost {msg['seq'] - last - 1} decisions")
        last = msg["seq"]
        speed = "reduced" if msg["label"] in SLOW_WHEN else "full"
        print(f"{msg['label']:<7} p={msg['scores'][msg['label']]:.2f} -> robot speed {speed}")
