<?xml version="1.0" encoding="UTF-8"?>

<!-- generated on 2026-12-12T12:25:05.293323+00:00 by Eclipse SUMO netconvert 1.28.0
<netconvertConfiguration xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation="http://sumo.dlr.de/xsd/netconvertConfiguration.xsd">

    <input>
        <node-files value="paper.nod.xml"/>
        <edge-files value="paper.edg.xml"/>
    </input>

    <output>
        <output-file value="paper.net.xml"/>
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

    <location netOffset="175.00,175.00" convBoundary="0.00,0.00,350.00,350.00" origBoundary="-175.00,-175.00,175.00,175.00" projParameter="!"/>

    <edge id=":r0_0" function="internal">
        <lane id=":r0_0_0" index="0" speed="6.34" length="9.38" width="3.50" shape="205.51,176.75 203.23,177.10 201.37,178.15 199.92,179.91 198.89,182.36"/>
    </edge>
    <edge id=":r0_1" function="internal">
        <lane id=":r0_1_0" index="0" speed="6.34" length="9.38" width="3.50" shape="198.89,167.64 199.92,170.09 201.37,171.85 203.23,172.90 205.51,173.25"/>
    </edge>
    <edge id=":r0_2" function="internal">
        <lane id=":r0_2_0" index="0" speed="8.33" length="14.91" width="3.50" shape="198.89,167.64 199.68,171.29 199.95,175.00 199.68,178.71 198.89,182.36"/>
    </edge>
    <edge id=":r1_0" function="internal">
        <lane id=":r1_0_0" index="0" speed="6.34" length="9.38" width="3.50" shape="173.25,205.51 172.90,203.23 171.85,201.37 170.09,199.92 167.64,198.89"/>
    </edge>
    <edge id=":r1_1" function="internal">
        <lane id=":r1_1_0" index="0" speed="6.34" length="9.38" width="3.50" shape="182.36,198.89 179.91,199.92 178.15,201.37 177.10,203.23 176.75,205.51"/>
    </edge>
    <edge id=":r1_2" function="internal">
        <lane id=":r1_2_0" index="0" speed="8.33" length="14.91" width="3.50" shape="182.36,198.89 178.71,199.68 175.00,199.95 171.29,199.68 167.64,198.89"/>
    </edge>
    <edge id=":r2_0" function="internal">
        <lane id=":r2_0_0" index="0" speed="6.34" length="9.38" width="3.50" shape="151.11,182.36 150.08,179.91 148.63,178.15 146.77,177.10 144.49,176.75"/>
    </edge>
    <edge id=":r2_1" function="internal">
        <lane id=":r2_1_0" index="0" speed="8.33" length="14.91" width="3.50" shape="151.11,182.36 150.32,178.71 150.05,175.00 150.32,171.29 151.11,167.64"/>
    </edge>
    <edge id=":r2_2" function="internal">
        <lane id=":r2_2_0" index="0" speed="6.34" length="9.38" width="3.50" shape="144.49,173.25 146.77,172.90 148.63,171.85 150.08,170.09 151.11,167.64"/>
    </edge>
    <edge id=":r3_0" function="internal">
        <lane id=":r3_0_0" index="0" speed="6.34" length="9.38" width="3.50" shape="176.75,144.49 177.10,146.77 178.15,148.63 179.91,150.08 182.36,151.11"/>
    </edge>
    <edge id=":r3_1" function="internal">
        <lane id=":r3_1_0" index="0" speed="6.34" length="9.38" width="3.50" shape="167.64,151.11 170.09,150.08 171.85,148.63 172.90,146.77 173.25,144.49"/>
    </edge>
    <edge id=":r3_2" function="internal">
        <lane id=":r3_2_0" index="0" speed="8.33" length="14.91" width="3.50" shape="167.64,151.11 171.29,150.32 175.00,150.05 178.71,150.32 182.36,151.11"/>
    </edge>

    <edge id="a0_in" from="o0" to="r0" priority="1">
        <lane id="a0_in_0" index="0" speed="13.89" length="144.49" width="3.50" shape="350.00,176.75 205.51,176.75"/>
    </edge>
    <edge id="a0_out" from="r0" to="o0" priority="1">
        <lane id="a0_out_0" index="0" speed="13.89" length="144.49" width="3.50" shape="205.51,173.25 350.00,173.25"/>
    </edge>
    <edge id="a1_in" from="o1" to="r1" priority="1">
        <lane id="a1_in_0" index="0" speed="13.89" length="144.49" width="3.50" shape="173.25,350.00 173.25,205.51"/>
    </edge>
    <edge id="a1_out" from="r1" to="o1" priority="1">
        <lane id="a1_out_0" index="0" speed="13.89" length="144.49" width="3.50" shape="176.75,205.51 176.75,350.00"/>
    </edge>
    <edge id="a2_in" from="o2" to="r2" priority="1">
        <lane id="a2_in_0" index="0" speed="13.89" length="144.49" width="3.50" shape="0.00,173.25 144.49,173.25"/>
    </edge>
    <edge id="a2_out" from="r2" to="o2" priority="1">
        <lane id="a2_out_0" index="0" speed="13.89" length="144.49" width="3.50" shape="144.49,176.75 0.00,176.75"/>
    </edge>
    <edge id="a3_in" from="o3" to="r3" priority="1">
        <lane id="a3_in_0" index="0" speed="13.89" length="144.49" width="3.50" shape="176.75,0.00 176.75,144.49"/>
    </edge>
    <edge id="a3_out" from="r3" to="o3" priority="1">
        <lane id="a3_out_0" index="0" speed="13.89" length="144.49" width="3.50" shape="173.25,144.49 173.25,0.00"/>
    </edge>
    <edge id="ring0" from="r0" to="r1" priority="2" spreadType="center" shape="200.00,175.00 199.97,176.31 199.86,177.61 199.69,178.91 199.45,180.20 199.15,181.47 198.78,182.73 198.34,183.96 197.84,185.17 197.28,186.35 196.65,187.50 195.97,188.62 195.23,189.69 194.43,190.73 193.58,191.73 192.68,192.68 191.73,193.58 190.73,194.43 189.69,195.23 188.62,195.97 187.50,196.65 186.35,197.28 185.17,197.84 183.96,198.34 182.73,198.78 181.47,199.15 180.20,199.45 178.91,199.69 177.61,199.86 176.31,199.97 175.00,200.00">
        <lane id="ring0_0" index="0" speed="8.33" length="24.33" width="3.50" shape="198.89,182.36 198.78,182.73 198.34,183.96 197.84,185.17 197.28,186.35 196.65,187.50 195.97,188.62 195.23,189.69 194.43,190.73 193.58,191.73 192.68,192.68 191.73,193.58 190.73,194.43 189.69,195.23 188.62,195.97 187.50,196.65 186.35,197.28 185.17,197.84 183.96,198.34 182.73,198.78 182.36,198.89"/>
    </edge>
    <edge id="ring1" from="r1" to="r2" priority="2" spreadType="center" shape="175.00,200.00 173.69,199.97 172.39,199.86 171.09,199.69 169.80,199.45 168.53,199.15 167.27,198.78 166.04,198.34 164.83,197.84 163.65,197.28 162.50,196.65 161.38,195.97 160.31,195.23 159.27,194.43 158.27,193.58 157.32,192.68 156.42,191.73 155.57,190.73 154.77,189.69 154.03,188.62 153.35,187.50 152.72,186.35 152.16,185.17 151.66,183.96 151.22,182.73 150.85,181.47 150.55,180.20 150.31,178.91 150.14,177.61 150.03,176.31 150.00,175.00">
        <lane id="ring1_0" index="0" speed="8.33" length="24.33" width="3.50" shape="167.64,198.89 167.27,198.78 166.04,198.34 164.83,197.84 163.65,197.28 162.50,196.65 161.38,195.97 160.31,195.23 159.27,194.43 158.27,193.58 157.32,192.68 156.42,191.73 155.57,190.73 154.77,189.69 154.03,188.62 153.35,187.50 152.72,186.35 152.16,185.17 151.66,183.96 151.22,182.73 151.11,182.36"/>
    </edge>
    <edge id="ring2" from="r2" to="r3" priority="2" spreadType="center" shape="150.00,175.00 150.03,173.69 150.14,172.39 150.31,171.09 150.55,169.80 150.85,168.53 151.22,167.27 151.66,166.04 152.16,164.83 152.72,163.65 153.35,162.50 154.03,161.38 154.77,160.31 155.57,159.27 156.42,158.27 157.32,157.32 158.27,156.42 159.27,155.57 160.31,154.77 161.38,154.03 162.50,153.35 163.65,152.72 164.83,152.16 166.04,151.66 167.27,151.22 168.53,150.85 169.80,150.55 171.09,150.31 172.39,150.14 173.69,150.03 175.00,150.00">
        <lane id="ring2_0" index="0" speed="8.33" length="24.33" width="3.50" shape="151.11,167.64 151.22,167.27 151.66,166.04 152.16,164.83 152.72,163.65 153.35,162.50 154.03,161.38 154.77,160.31 155.57,159.27 156.42,158.27 157.32,157.32 158.27,156.42 159.27,155.57 160.31,154.77 161.38,154.03 162.50,153.35 163.65,152.72 164.83,152.16 166.04,151.66 167.27,151.22 167.64,151.11"/>
    </edge>
    <edge id="ring3" from="r3" to="r0" priority="2" spreadType="center" shape="175.00,150.00 176.31,150.03 177.61,150.14 178.91,150.31 180.20,150.55 181.47,150.85 182.73,151.22 183.96,151.66 185.17,152.16 186.35,152.72 187.50,153.35 188.62,154.03 189.69,154.77 190.73,155.57 191.73,156.42 192.68,157.32 193.58,158.27 194.43,159.27 195.23,160.31 195.97,161.38 196.65,162.50 197.28,163.65 197.84,164.83 198.34,166.04 198.78,167.27 199.15,168.53 199.45,169.80 199.69,171.09 199.86,172.39 199.97,173.69 200.00,175.00">
        <lane id="ring3_0" index="0" speed="8.33" length="24.33" width="3.50" shape="182.36,151.11 182.73,151.22 183.96,151.66 185.17,152.16 186.35,152.72 187.50,153.35 188.62,154.03 189.69,154.77 190.73,155.57 191.73,156.42 192.68,157.32 193.58,158.27 194.43,159.27 195.23,160.31 195.97,161.38 196.65,162.50 197.28,163.65 197.84,164.83 198.34,166.04 198.78,167.27 198.89,167.64"/>
    </edge>

    <junction id="o0" type="dead_end" x="350.00" y="175.00" incLanes="a0_out_0" intLanes="" shape="350.00,175.00 350.00,171.50 350.00,175.00"/>
    <junction id="o1" type="dead_end" x="175.00" y="350.00" incLanes="a1_out_0" intLanes="" shape="175.00,350.00 178.50,350.00 175.00,350.00"/>
    <junction id="o2" type="dead_end" x="0.00" y="175.00" incLanes="a2_out_0" intLanes="" shape="0.00,175.00 0.00,178.50 0.00,175.00"/>
    <junction id="o3" type="dead_end" x="175.00" y="0.00" incLanes="a3_out_0" intLanes="" shape="175.00,0.00 171.50,0.00 175.00,0.00"/>
    <junction id="r0" type="priority" x="200.00" y="175.00" incLanes="a0_in_0 ring3_0" intLanes=":r0_0_0 :r0_1_0 :r0_2_0" shape="205.51,178.50 205.51,171.50 204.00,171.31 203.35,171.07 202.75,170.73 202.21,170.29 201.74,169.76 201.33,169.13 200.98,168.41 200.70,167.59 197.07,167.69 197.80,169.78 198.35,171.52 198.72,173.01 198.90,174.35 198.90,175.65 198.72,176.99 198.35,178.48 197.80,180.22 197.07,182.31 200.70,182.41 201.33,180.87 201.74,180.24 202.21,179.71 202.75,179.27 203.35,178.93 204.00,178.69 204.73,178.55" radius="4.00">
        <request index="0" response="100" foes="100" cont="0"/>
        <request index="1" response="000" foes="000" cont="0"/>
        <request index="2" response="000" foes="001" cont="0"/>
    </junction>
    <junction id="r1" type="priority" x="175.00" y="200.00" incLanes="a1_in_0 ring0_0" intLanes=":r1_0_0 :r1_1_0 :r1_2_0" shape="171.50,205.51 178.50,205.51 178.69,204.00 178.93,203.35 179.27,202.75 179.71,202.21 180.24,201.74 180.87,201.33 181.59,200.98 182.41,200.70 182.31,197.07 180.22,197.80 178.48,198.35 176.99,198.72 175.65,198.90 174.35,198.90 173.01,198.72 171.52,198.35 169.78,197.80 167.69,197.07 167.59,200.70 169.13,201.33 169.76,201.74 170.29,202.21 170.73,202.75 171.07,203.35 171.31,204.00 171.45,204.73" radius="4.00">
        <request index="0" response="100" foes="100" cont="0"/>
        <request index="1" response="000" foes="000" cont="0"/>
        <request index="2" response="000" foes="001" cont="0"/>
    </junction>
    <junction id="r2" type="priority" x="150.00" y="175.00" incLanes="ring1_0 a2_in_0" intLanes=":r2_0_0 :r2_1_0 :r2_2_0" shape="149.30,182.41 152.93,182.31 152.20,180.22 151.65,178.48 151.28,176.99 151.10,175.65 151.10,174.35 151.28,173.01 151.65,171.52 152.20,169.78 152.93,167.69 149.30,167.59 148.67,169.13 148.26,169.76 147.79,170.29 147.25,170.73 146.65,171.07 146.00,171.31 145.27,171.45 144.49,171.50 144.49,178.50 146.00,178.69 146.65,178.93 147.25,179.27 147.79,179.71 148.26,180.24 148.67,180.87 149.02,181.59" radius="4.00">
        <request index="0" response="000" foes="000" cont="0"/>
        <request index="1" response="000" foes="100" cont="0"/>
        <request index="2" response="010" foes="010" cont="0"/>
    </junction>
    <junction id="r3" type="priority" x="175.00" y="150.00" incLanes="a3_in_0 ring2_0" intLanes=":r3_0_0 :r3_1_0 :r3_2_0" shape="182.31,152.93 182.41,149.30 180.87,148.67 180.24,148.26 179.71,147.79 179.27,147.25 178.93,146.65 178.69,146.00 178.55,145.27 178.50,144.49 171.50,144.49 171.31,146.00 171.07,146.65 170.73,147.25 170.29,147.79 169.76,148.26 169.13,148.67 168.41,149.02 167.59,149.30 167.69,152.93 169.78,152.20 171.52,151.65 173.01,151.28 174.35,151.10 175.65,151.10 176.99,151.28 178.48,151.65 180.22,152.20" radius="4.00">
        <request index="0" response="100" foes="100" cont="0"/>
        <request index="1" response="000" foes="000" cont="0"/>
        <request index="2" response="000" foes="001" cont="0"/>
    </junction>

    <connection from="a0_in" to="ring0" fromLane="0" toLane="0" via=":r0_0_0" dir="r" state="m" visibility="9.00"/>
    <connection from="a1_in" to="ring1" fromLane="0" toLane="0" via=":r1_0_0" dir="r" state="m" visibility="9.00"/>
    <connection from="a2_in" to="ring2" fromLane="0" toLane="0" via=":r2_2_0" dir="r" state="m" visibility="9.00"/>
    <connection from="a3_in" to="ring3" fromLane="0" toLane="0" via=":r3_0_0" dir="r" state="m" visibility="9.00"/>
    <connection from="ring0" to="a1_out" fromLane="0" toLane="0" via=":r1_1_0" dir="r" state="M"/>
    <connection from="ring0" to="ring1" fromLane="0" toLane="0" via=":r1_2_0" dir="s" state="M"/>
    <connection from="ring1" to="a2_out" fromLane="0" toLane="0" via=":r2_0_0" dir="r" state="M"/>
    <connection from="ring1" to="ring2" fromLane="0" toLane="0" via=":r2_1_0" dir="s" state="M"/>
    <connection from="ring2" to="a3_out" fromLane="0" toLane="0" via=":r3_1_0" dir="r" state="M"/>
    <connection from="ring2" to="ring3" fromLane="0" toLane="0" via=":r3_2_0" dir="s" state="M"/>
    <connection from="ring3" to="a0_out" fromLane="0" toLane="0" via=":r0_1_0" dir="r" state="M"/>
    <connection from="ring3" to="ring0" fromLane="0" toLane="0" via=":r0_2_0" dir="s" state="M"/>

    <connection from=":r0_0" to="ring0" fromLane="0" toLane="0" dir="r" state="M"/>
    <connection from=":r0_1" to="a0_out" fromLane="0" toLane="0" dir="r" state="M"/>
    <connection from=":r0_2" to="ring0" fromLane="0" toLane="0" dir="s" state="M"/>
    <connection from=":r1_0" to="ring1" fromLane="0" toLane="0" dir="r" state="M"/>
    <connection from=":r1_1" to="a1_out" fromLane="0" toLane="0" dir="r" state="M"/>
    <connection from=":r1_2" to="ring1" fromLane="0" toLane="0" dir="s" state="M"/>
    <connection from=":r2_0" to="a2_out" fromLane="0" toLane="0" dir="r" state="M"/>
    <connection from=":r2_1" to="ring2" fromLane="0" toLane="0" dir="s" state="M"/>
    <connection from=":r2_2" to="ring2" fromLane="0" toLane="0" dir="r" state="M"/>
    <connection from=":r3_0" to="ring3" fromLane="0" toLane="0" dir="r" state="M"/>
    <connection from=":r3_1" to="a3_out" fromLane="0" toLane="0" dir="r" state="M"/>
    <connection from=":r3_2" to="ring3" fromLane="0" toLane="0" dir="s" state="M"/>

    <roundabout nodes="r0 r1 r2 r3" edges="ring0 ring1 ring2 ring3"/>

</net>
