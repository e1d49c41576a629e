<?xml version='1.0' encoding='UTF-8'?>
<nodes>
    <node id="r0" x="25.00" y="0.00" type="priority" radius="4.00" />
    <node id="o0" x="175.00" y="0.00" type="dead_end" />
    <node id="r1" x="0.00" y="25.00" type="priority" radius="4.00" />
    <node id="o1" x="0.00" y="175.00" type="dead_end" />
    <node id="r2" x="-25.00" y="0.00" type="priority" radius="4.00" />
    <node id="o2" x="-175.00" y="0.00" type="dead_end" />
    <node id="r3" x="-0.00" y="-25.00" type="priority" radius="4.00" />
    <node id="o3" x="-0.00" y="-175.00" type="dead_end" />
</nodes>
