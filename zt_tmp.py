import json, sys, time, zenoh
from companion.wire import zenoh_config
ep = "tcp/127.0.0.1:17690"
ca = zenoh_config(listen=[ep]); ca.insert_json5("mode", '"router"')
for kv in sys.argv[1:]:
    k, v = kv.split("=", 1); ca.insert_json5(k, v)
a = zenoh.open(ca)
b = zenoh.open(zenoh_config(connect=[ep], listen=["tcp/127.0.0.1:17691"]))
c = zenoh.open(zenoh_config(connect=[ep]))
got, gota = [], []
c.declare_subscriber("t/x", lambda s: got.append(s.payload.to_bytes()))
time.sleep(0.5)
pub = b.declare_publisher("t/x")
time.sleep(0.5)
for i in range(5): pub.put(b"x")
time.sleep(0.5)
print(sys.argv[1:], "C got", len(got))
for s in (a,b,c): s.close()
