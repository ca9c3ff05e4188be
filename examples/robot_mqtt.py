"""A robot program that subscribes to dmt22's decisions on an MQTT broker and acts on the label.

    dmt22 live model.onnx --udp 8991 --publish "mqtt://127.0.0.1/cell1/dmt22?qos=1"
    python examples/robot_mqtt.py 127.0.0.1 cell1/dmt22 [PORT]

Needs paho-mqtt (pip install 'dmt22[mqtt]'); paho reconnects after a broker restart.
"""

import json
import sys

import paho.mqtt.client as mqtt

SLOW_WHEN = {"PickUp", "Place", "Screw"}  # the person's hands are in the shared workspace
host, topic, port = (sys.argv[1:] + ["127.0.0.1", "cell1/dmt22", "1883"][len(sys.argv) - 1 :])[:3]


def on_message(client: mqtt.Client, userdata: object, message: mqtt.MQTTMessage) -> None:
    """Act on one decision."""
    msg = json.loads(message.payload)
    speed = "reduced" if msg["label"] in SLOW_WHEN else "full"
    print(f"{msg['seq']:6d} {msg['label']:<7} -> robot speed {speed}")


robot = mqtt.Client(mqtt.CallbackAPIVersion.VERSION2)
robot.on_connect = lambda client, *_: client.subscribe(topic, qos=1)  # again after a reconnect
robot.on_message = on_message
robot.connect(host, int(port))
robot.loop_forever()
