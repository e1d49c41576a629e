<?xml version='1.0' encoding='UTF-8'?>
<nodes>
    <node id="r0" x="32.00" y="0.00" type="priority" radius="5.00" />
    <node id="o0" x="182.00" y="0.00" type="dead_end" />
    <node id="r1" x="0.00" y="32.00" type="priority" radius="5.00" />
    <node id="o1" x="0.00" y="182.00" type="dead_end" />
    <node id="r2" x="-32.00" y="0.00" type="priority" radius="5.00" />
    <node id="o2" x="-182.00" y="0.00" type="dead_end" />
    <node id="r3" x="-0.00" y="-32.00" type="priority" radius="5.00" />
    <node id="o3" x="-0.00" y="-182.00" type="dead_end" />
</nodes>
