<?xml version="1.0" encoding="UTF-8"?>

<!-- generated on 2026-12-12T12:25:05.848641+00:00 by Eclipse SUMO netconvert 1.28.0
<netconvertConfiguration xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation="http://sumo.dlr.de/xsd/netconvertConfiguration.xsd">

    <input>
        <node-files value="three-arm.nod.xml"/>
        <edge-files value="three-arm.edg.xml"/>
    </input>

    <output>
        <output-file value="three-arm.net.xml"/>
        <output.original-names value="false"/>
    </output>

    <processing>
        <roundabouts.guess value="false"/>
    </processing>

    <junctions>
        <no-turnarounds value="true"/>
        <junctions.corner-detail value="8"/>
        <junctions.limit-turn-speed value="4.0"/>
    </junctions>

    <report>
        <no-warnings value="true"/>
    </report>

</netconvertConfiguration>
-->

<net version="1.20" junctionCornerDetail="8" limitTurnSpeed="4.00" xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation="http://sumo.dlr.de/xsd/net_file.xsd">

    <location netOffset="114.91,144.89" convBoundary="0.00,0.00,259.80,241.31" origBoundary="-114.91,-144.89,144.89,96.42" projParameter="!"/>

    <edge id=":r0_0" function="internal">
        <lane id=":r0_0_0" index="0" speed="6.66" length="9.36" width="3.50" shape="139.05,153.17 136.90,152.96 134.84,153.48 132.88,154.74 131.01,156.75"/>
    </edge>
    <edge id=":r0_1" function="internal">
        <lane id=":r0_1_0" index="0" speed="6.67" length="9.36" width="3.50" shape="134.78,142.68 135.41,145.35 136.48,147.43 137.99,148.91 139.96,149.79"/>
    </edge>
    <edge id=":r0_2" function="internal">
        <lane id=":r0_2_0" index="0" speed="7.50" length="14.95" width="3.50" shape="134.78,142.68 134.94,146.48 134.36,150.09 133.05,153.51 131.01,156.75"/>
    </edge>
    <edge id=":r1_0" function="internal">
        <lane id=":r1_0_0" index="0" speed="6.64" length="9.38" width="3.50" shape="105.33,162.44 102.81,161.40 100.50,161.08 98.40,161.48 96.53,162.60"/>
    </edge>
    <edge id=":r1_1" function="internal">
        <lane id=":r1_1_0" index="0" speed="7.50" length="14.91" width="3.50" shape="105.33,162.44 102.22,160.37 99.57,157.76 97.46,154.70 95.96,151.28"/>
    </edge>
    <edge id=":r1_2" function="internal">
        <lane id=":r1_2_0" index="0" speed="6.63" length="9.38" width="3.50" shape="94.28,159.92 95.71,158.27 96.47,156.28 96.55,153.95 95.96,151.28"/>
    </edge>
    <edge id=":r2_0" function="internal">
        <lane id=":r2_0_0" index="0" speed="6.67" length="9.36" width="3.50" shape="110.01,119.84 110.89,121.81 112.37,123.32 114.45,124.39 117.12,125.02"/>
    </edge>
    <edge id=":r2_1" function="internal">
        <lane id=":r2_1_0" index="0" speed="6.65" length="9.39" width="3.50" shape="103.05,128.80 105.06,126.95 106.33,124.98 106.85,122.92 106.63,120.75"/>
    </edge>
    <edge id=":r2_2" function="internal">
        <lane id=":r2_2_0" index="0" speed="7.50" length="14.93" width="3.50" shape="103.05,128.80 106.23,126.84 109.72,125.53 113.39,124.90 117.12,125.02"/>
    </edge>

    <edge id="a0_in" from="o0" to="r0" priority="1">
        <lane id="a0_in_0" index="0" speed="13.89" length="124.54" width="3.50" shape="259.35,185.40 139.05,153.17"/>
    </edge>
    <edge id="a0_out" from="r0" to="o0" priority="1">
        <lane id="a0_out_0" index="0" speed="13.89" length="124.54" width="3.50" shape="139.96,149.79 260.25,182.02"/>
    </edge>
    <edge id="a1_in" from="o1" to="r1" priority="1">
        <lane id="a1_in_0" index="0" speed="13.89" length="124.53" width="3.50" shape="-1.12,239.97 94.28,159.92"/>
    </edge>
    <edge id="a1_out" from="r1" to="o1" priority="1">
        <lane id="a1_out_0" index="0" speed="13.89" length="124.53" width="3.50" shape="96.53,162.60 1.12,242.65"/>
    </edge>
    <edge id="a2_in" from="o2" to="r2" priority="1">
        <lane id="a2_in_0" index="0" speed="13.89" length="124.54" width="3.50" shape="77.78,-0.45 110.01,119.84"/>
    </edge>
    <edge id="a2_out" from="r2" to="o2" priority="1">
        <lane id="a2_out_0" index="0" speed="13.89" length="124.54" width="3.50" shape="106.63,120.75 74.40,0.45"/>
    </edge>
    <edge id="ring0" from="r0" to="r1" priority="2" spreadType="center" shape="134.23,150.07 133.93,151.06 133.59,152.04 133.19,153.00 132.75,153.94 132.25,154.85 131.71,155.74 131.12,156.60 130.49,157.42 129.82,158.22 129.11,158.97 128.36,159.69 127.57,160.37 126.75,161.01 125.90,161.60 125.02,162.15 124.11,162.65 123.17,163.10 122.22,163.51 121.24,163.86 120.25,164.16 119.24,164.42 118.22,164.61 117.19,164.76 116.16,164.85 115.12,164.89 114.08,164.87 113.04,164.80 112.01,164.68 110.99,164.50 109.97,164.27 108.98,163.99 107.99,163.66 107.03,163.27 106.08,162.84 105.16,162.35 104.27,161.82 103.40,161.25 102.57,160.63 101.77,159.97 101.00,159.27 100.28,158.52 99.59,157.75">
        <lane id="ring0_0" index="0" speed="7.50" length="28.71" width="3.50" shape="131.01,156.75 130.49,157.42 129.82,158.22 129.11,158.97 128.36,159.69 127.57,160.37 126.75,161.01 125.90,161.60 125.02,162.15 124.11,162.65 123.17,163.10 122.22,163.51 121.24,163.86 120.25,164.16 119.24,164.42 118.22,164.61 117.19,164.76 116.16,164.85 115.12,164.89 114.08,164.87 113.04,164.80 112.01,164.68 110.99,164.50 109.97,164.27 108.98,163.99 107.99,163.66 107.03,163.27 106.08,162.84 105.33,162.44"/>
    </edge>
    <edge id="ring1" from="r1" to="r2" priority="2" spreadType="center" shape="99.59,157.75 98.95,156.94 98.35,156.10 97.79,155.24 97.28,154.34 96.82,153.42 96.41,152.48 96.04,151.52 95.72,150.54 95.46,149.55 95.25,148.54 95.08,147.52 94.97,146.50 94.92,145.47 94.92,144.44 94.96,143.41 95.07,142.39 95.22,141.37 95.43,140.36 95.69,139.37 96.00,138.39 96.36,137.42 96.76,136.48 97.22,135.56 97.73,134.66 98.27,133.79 98.87,132.95 99.50,132.14 100.18,131.36 100.90,130.62 101.65,129.92 102.44,129.26 103.26,128.64 104.11,128.06 104.99,127.52 105.89,127.04 106.82,126.60 107.78,126.21 108.75,125.86 109.73,125.57">
        <lane id="ring1_0" index="0" speed="7.50" length="25.21" width="3.50" shape="95.96,151.28 95.72,150.54 95.46,149.55 95.25,148.54 95.08,147.52 94.97,146.50 94.92,145.47 94.92,144.44 94.96,143.41 95.07,142.39 95.22,141.37 95.43,140.36 95.69,139.37 96.00,138.39 96.36,137.42 96.76,136.48 97.22,135.56 97.73,134.66 98.27,133.79 98.87,132.95 99.50,132.14 100.18,131.36 100.90,130.62 101.65,129.92 102.44,129.26 103.05,128.80"/>
    </edge>
    <edge id="ring2" from="r2" to="r0" priority="2" spreadType="center" shape="109.73,125.57 110.75,125.33 111.78,125.14 112.82,125.00 113.86,124.92 114.91,124.89 115.96,124.92 117.00,125.00 118.04,125.14 119.07,125.33 120.09,125.57 121.09,125.87 122.08,126.22 123.04,126.62 123.99,127.07 124.91,127.57 125.80,128.12 126.67,128.71 127.50,129.35 128.29,130.03 129.05,130.75 129.77,131.51 130.45,132.30 131.09,133.13 131.68,134.00 132.23,134.89 132.73,135.81 133.18,136.76 133.58,137.72 133.93,138.71 134.23,139.71 134.47,140.73 134.66,141.76 134.80,142.80 134.88,143.84 134.91,144.89 134.88,145.94 134.80,146.98 134.66,148.02 134.47,149.05 134.23,150.07">
        <lane id="ring2_0" index="0" speed="7.50" length="26.97" width="3.50" shape="117.12,125.02 118.04,125.14 119.07,125.33 120.09,125.57 121.09,125.87 122.08,126.22 123.04,126.62 123.99,127.07 124.91,127.57 125.80,128.12 126.67,128.71 127.50,129.35 128.29,130.03 129.05,130.75 129.77,131.51 130.45,132.30 131.09,133.13 131.68,134.00 132.23,134.89 132.73,135.81 133.18,136.76 133.58,137.72 133.93,138.71 134.23,139.71 134.47,140.73 134.66,141.76 134.78,142.68"/>
    </edge>

    <junction id="o0" type="dead_end" x="259.80" y="183.71" incLanes="a0_out_0" intLanes="" shape="259.80,183.71 260.71,180.33 259.80,183.71"/>
    <junction id="o1" type="dead_end" x="0.00" y="241.31" incLanes="a1_out_0" intLanes="" shape="-0.00,241.31 2.25,243.99 -0.00,241.31"/>
    <junction id="o2" type="dead_end" x="76.09" y="0.00" incLanes="a2_out_0" intLanes="" shape="76.09,0.00 72.71,0.91 76.09,0.00"/>
    <junction id="r0" type="priority" x="134.23" y="150.07" incLanes="a0_in_0 ring2_0" intLanes=":r0_0_0 :r0_1_0 :r0_2_0" shape="138.60,154.86 140.41,148.10 139.00,147.53 138.42,147.12 137.92,146.64 137.49,146.08 137.14,145.45 136.87,144.73 136.69,143.94 136.58,143.07 132.96,142.27 133.14,145.62 133.01,147.24 132.74,148.83 132.33,150.37 131.77,151.88 131.07,153.35 130.22,154.79 129.23,156.18 132.76,157.30 133.85,156.01 134.44,155.53 135.06,155.15 135.71,154.88 136.39,154.72 137.09,154.66 137.83,154.71" radius="4.00">
        <request index="0" response="100" foes="100" cont="0"/>
        <request index="1" response="000" foes="000" cont="0"/>
        <request index="2" response="000" foes="001" cont="0"/>
    </junction>
    <junction id="r1" type="priority" x="99.59" y="157.75" incLanes="ring0_0 a1_in_0" intLanes=":r1_0_0 :r1_1_0 :r1_2_0" shape="103.98,163.68 106.70,161.19 104.78,160.14 103.22,159.22 101.97,158.34 100.95,157.44 100.12,156.45 99.42,155.30 98.77,153.91 98.13,152.22 97.43,150.15 94.51,152.40 94.95,154.03 95.01,154.78 94.96,155.51 94.81,156.19 94.56,156.84 94.19,157.46 93.73,158.04 93.15,158.58 97.65,163.95 98.94,163.12 99.60,162.87 100.29,162.73 100.99,162.70 101.71,162.78 102.45,162.97 103.20,163.27" radius="4.00">
        <request index="0" response="000" foes="000" cont="0"/>
        <request index="1" response="000" foes="100" cont="0"/>
        <request index="2" response="010" foes="010" cont="0"/>
    </junction>
    <junction id="r2" type="priority" x="109.73" y="125.57" incLanes="a2_in_0 ring1_0" intLanes=":r2_0_0 :r2_1_0 :r2_2_0" shape="117.53,126.84 116.73,123.22 115.07,122.93 114.35,122.66 113.72,122.31 113.16,121.88 112.68,121.38 112.27,120.80 111.95,120.13 111.70,119.39 104.94,121.20 105.14,122.71 105.09,123.42 104.92,124.10 104.65,124.75 104.27,125.37 103.79,125.95 103.20,126.51 102.50,127.04 103.60,130.58 106.24,128.75 107.69,128.03 109.19,127.47 110.74,127.04 112.35,126.77 114.02,126.64 115.75,126.67" radius="4.00">
        <request index="0" response="100" foes="100" cont="0"/>
        <request index="1" response="000" foes="000" cont="0"/>
        <request index="2" response="000" foes="001" cont="0"/>
    </junction>

    <connection from="a0_in" to="ring0" fromLane="0" toLane="0" via=":r0_0_0" dir="r" state="m" visibility="9.00"/>
    <connection from="a1_in" to="ring1" fromLane="0" toLane="0" via=":r1_2_0" dir="r" state="m" visibility="9.00"/>
    <connection from="a2_in" to="ring2" fromLane="0" toLane="0" via=":r2_0_0" dir="r" state="m" visibility="9.00"/>
    <connection from="ring0" to="a1_out" fromLane="0" toLane="0" via=":r1_0_0" dir="r" state="M"/>
    <connection from="ring0" to="ring1" fromLane="0" toLane="0" via=":r1_1_0" dir="s" state="M"/>
    <connection from="ring1" to="a2_out" fromLane="0" toLane="0" via=":r2_1_0" dir="r" state="M"/>
    <connection from="ring1" to="ring2" fromLane="0" toLane="0" via=":r2_2_0" dir="s" state="M"/>
    <connection from="ring2" to="a0_out" fromLane="0" toLane="0" via=":r0_1_0" dir="r" state="M"/>
    <connection from="ring2" to="ring0" fromLane="0" toLane="0" via=":r0_2_0" dir="s" state="M"/>

    <connection from=":r0_0" to="ring0" fromLane="0" toLane="0" dir="r" state="M"/>
    <connection from=":r0_1" to="a0_out" fromLane="0" toLane="0" dir="r" state="M"/>
    <connection from=":r0_2" to="ring0" fromLane="0" toLane="0" dir="s" state="M"/>
    <connection from=":r1_0" to="a1_out" fromLane="0" toLane="0" dir="r" state="M"/>
    <connection from=":r1_1" to="ring1" fromLane="0" toLane="0" dir="s" state="M"/>
    <connection from=":r1_2" to="ring1" fromLane="0" toLane="0" dir="r" state="M"/>
    <connection from=":r2_0" to="ring2" fromLane="0" toLane="0" dir="r" state="M"/>
    <connection from=":r2_1" to="a2_out" fromLane="0" toLane="0" dir="r" state="M"/>
    <connection from=":r2_2" to="ring2" fromLane="0" toLane="0" dir="s" state="M"/>

    <roundabout nodes="r0 r1 r2" edges="ring0 ring1 ring2"/>

</net>
