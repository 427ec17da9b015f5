"""A stand-in for the Fetch's ROS 1 drivers, written with rospy (Debian's python3-rospy):
the head camera (RGB, registered depth, camera_info), odometry and tf as the Fetch names
them, and a /cmd_vel subscriber. Every Twist received is printed on stdout as
`twist <unix time> <linear.x> <angular.z>`, so a test can check what the bridge sent.

Usage: fake_fetch.py WIDTH HEIGHT DEPTH_ENCODING SECONDS
"""

import math
import struct
import sys
import time

import rospy
from geometry_msgs.msg import TransformStamped, Twist
from nav_msgs.msg import Odometry
from sensor_msgs.msg import CameraInfo, Image
from tf2_msgs.msg import TFMessage

# Quaternion (x, y, z, w) from base_link (x forward, z up) to an optical frame
# (x right, y down, z forward).
OPTICAL = (-0.5, 0.5, -0.5, 0.5)
CAMERA_HEIGHT = 1.0
DEPTH_M = 1.5


def transform(parent, child, xyz, q, stamp):
    t = TransformStamped()
    t.header.stamp = stamp
    t.header.frame_id = parent
    t.child_frame_id = child
    t.transform.translation.x, t.transform.translation.y, t.transform.translation.z = xyz
    (
        t.transform.rotation.x,
        t.transform.rotation.y,
        t.transform.rotation.z,
        t.transform.rotation.w,
    ) = q
    return t


def main():
    width, height, depth_encoding, seconds = (
        int(sys.argv[1]),
        int(sys.argv[2]),
        sys.argv[3],
        float(sys.argv[4]),
    )
    rospy.init_node("fake_fetch", disable_signals=True)
    rgb_pub = rospy.Publisher("/head_camera/rgb/image_raw", Image, queue_size=2)
    depth_pub = rospy.Publisher(
        "/head_camera/depth_registered/image_raw", Image, queue_size=2
    )
    info_pub = rospy.Publisher("/head_camera/rgb/camera_info", CameraInfo, queue_size=2)
    odom_pub = rospy.Publisher("/odom", Odometry, queue_size=10)
    tf_pub = rospy.Publisher("/tf", TFMessage, queue_size=10)
    static_pub = rospy.Publisher("/tf_static", TFMessage, queue_size=1, latch=True)

    def on_twist(msg):
        print("twist %.6f %.6f %.6f" % (time.time(), msg.linear.x, msg.angular.z), flush=True)

    rospy.Subscriber("/cmd_vel", Twist, on_twist, queue_size=100)

    static_pub.publish(
        TFMessage(
            [
                transform(
                    "base_link",
                    "head_camera_rgb_optical_frame",
                    (0.0, 0.0, CAMERA_HEIGHT),
                    OPTICAL,
                    rospy.Time.now(),
                )
            ]
        )
    )
    # BGR: blue left half, red right half, so a test can tell the channel order.
    row = b"".join(
        (b"\xff\x00\x00" if x < width // 2 else b"\x00\x00\xff") for x in range(width)
    )
    bgr = row * height
    if depth_encoding == "16UC1":
        depth = struct.pack("<H", int(DEPTH_M * 1000)) * (width * height)
        depth_step = 2 * width
    else:
        depth = struct.pack("<f", DEPTH_M) * (width * height)
        depth_step = 4 * width
    info = CameraInfo()
    info.width, info.height = width, height
    f = 0.5 * width / math.tan(math.radians(29.0))
    info.K = [f, 0.0, (width - 1) / 2.0, 0.0, f, (height - 1) / 2.0, 0.0, 0.0, 1.0]
    print("ready", flush=True)

    start = time.time()
    x = 0.0
    k = 0
    rate = rospy.Rate(50)
    while time.time() - start < seconds and not rospy.is_shutdown():
        now = rospy.Time.now()
        x += 0.002
        odom = Odometry()
        odom.header.stamp = now
        odom.header.frame_id = "odom"
        odom.child_frame_id = "base_link"
        odom.pose.pose.position.x = x
        odom.pose.pose.orientation.w = 1.0
        odom.twist.twist.linear.x = 0.1
        odom_pub.publish(odom)
        tf_pub.publish(
            TFMessage([transform("odom", "base_link", (x, 0.0, 0.0), (0, 0, 0, 1), now)])
        )
        if k % 3 == 0:  # about 15 Hz
            for pub, enc, step, data in (
                (rgb_pub, "bgr8", 3 * width, bgr),
                (depth_pub, depth_encoding, depth_step, depth),
            ):
                img = Image()
                img.header.stamp = now
                img.header.frame_id = "head_camera_rgb_optical_frame"
                img.width, img.height = width, height
                img.encoding, img.step, img.data = enc, step, data
                pub.publish(img)
            info.header.stamp = now
            info_pub.publish(info)
        k += 1
        rate.sleep()
    rospy.signal_shutdown("done")


if __name__ == "__main__":
    try:
        main()
    except KeyboardInterrupt:  # the test stops us with SIGINT
        pass
