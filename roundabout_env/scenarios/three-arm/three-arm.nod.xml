<?xml version='1.0' encoding='UTF-8'?>
<nodes>
    <node id="r0" x="19.32" y="5.18" type="priority" radius="4.00" />
    <node id="o0" x="144.89" y="38.82" type="dead_end" />
    <node id="r1" x="-15.32" y="12.86" type="priority" radius="4.00" />
    <node id="o1" x="-114.91" y="96.42" type="dead_end" />
    <node id="r2" x="-5.18" y="-19.32" type="priority" radius="4.00" />
    <node id="o2" x="-38.82" y="-144.89" type="dead_end" />
</nodes>
