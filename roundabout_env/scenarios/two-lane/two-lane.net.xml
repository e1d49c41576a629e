<?xml version="1.0" encoding="UTF-8"?>

<!-- generated on 2026-12-12T12:25:05.735208+00:00 by Eclipse SUMO netconvert 1.28.0
<netconvertConfiguration xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation="http://sumo.dlr.de/xsd/netconvertConfiguration.xsd">

    <input>
        <node-files value="two-lane.nod.xml"/>
        <edge-files value="two-lane.edg.xml"/>
    </input>

    <output>
        <output-file value="two-lane.net.xml"/>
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

    <location netOffset="182.00,182.00" convBoundary="0.00,0.00,364.00,364.00" origBoundary="-182.00,-182.00,182.00,182.00" projParameter="!"/>

    <edge id=":r0_0" function="internal">
        <lane id=":r0_0_0" index="0" speed="7.05" length="11.19" width="3.50" shape="221.80,187.25 219.09,187.66 216.82,188.87 215.00,190.90 213.63,193.75"/>
        <lane id=":r0_0_1" index="1" speed="8.66" length="16.41" width="3.50" shape="221.80,183.75 218.13,184.37 214.92,186.21 212.19,189.30 209.92,193.61"/>
    </edge>
    <edge id=":r0_2" function="internal">
        <lane id=":r0_2_0" index="0" speed="7.05" length="11.19" width="3.50" shape="213.63,170.25 215.00,173.10 216.82,175.13 219.09,176.34 221.80,176.75"/>
        <lane id=":r0_2_1" index="1" speed="7.72" length="13.59" width="3.50" shape="213.63,170.25 215.47,174.63 217.44,177.75 219.55,179.63 221.80,180.25"/>
    </edge>
    <edge id=":r0_4" function="internal">
        <lane id=":r0_4_0" index="0" speed="9.72" length="24.07" width="3.50" shape="213.63,170.25 215.51,176.58 216.13,182.00 215.51,187.42 213.63,193.75"/>
        <lane id=":r0_4_1" index="1" speed="9.72" length="24.07" width="3.50" shape="209.92,170.39 212.07,176.62 212.78,182.00 212.07,187.38 209.92,193.61"/>
    </edge>
    <edge id=":r1_0" function="internal">
        <lane id=":r1_0_0" index="0" speed="7.05" length="11.19" width="3.50" shape="176.75,221.80 176.34,219.09 175.13,216.82 173.10,215.00 170.25,213.63"/>
        <lane id=":r1_0_1" index="1" speed="8.66" length="16.41" width="3.50" shape="180.25,221.80 179.63,218.13 177.79,214.92 174.70,212.19 170.39,209.92"/>
    </edge>
    <edge id=":r1_2" function="internal">
        <lane id=":r1_2_0" index="0" speed="7.05" length="11.19" width="3.50" shape="193.75,213.63 190.90,215.00 188.87,216.82 187.66,219.09 187.25,221.80"/>
        <lane id=":r1_2_1" index="1" speed="7.72" length="13.59" width="3.50" shape="193.75,213.63 189.37,215.47 186.25,217.44 184.37,219.55 183.75,221.80"/>
    </edge>
    <edge id=":r1_4" function="internal">
        <lane id=":r1_4_0" index="0" speed="9.72" length="24.07" width="3.50" shape="193.75,213.63 187.42,215.51 182.00,216.13 176.58,215.51 170.25,213.63"/>
        <lane id=":r1_4_1" index="1" speed="9.72" length="24.07" width="3.50" shape="193.61,209.92 187.38,212.07 182.00,212.78 176.62,212.07 170.39,209.92"/>
    </edge>
    <edge id=":r2_0" function="internal">
        <lane id=":r2_0_0" index="0" speed="7.05" length="11.19" width="3.50" shape="150.37,193.75 149.00,190.90 147.18,188.87 144.91,187.66 142.20,187.25"/>
        <lane id=":r2_0_1" index="1" speed="7.72" length="13.59" width="3.50" shape="150.37,193.75 148.53,189.37 146.56,186.25 144.45,184.37 142.20,183.75"/>
    </edge>
    <edge id=":r2_2" function="internal">
        <lane id=":r2_2_0" index="0" speed="9.72" length="24.07" width="3.50" shape="150.37,193.75 148.49,187.42 147.87,182.00 148.49,176.58 150.37,170.25"/>
        <lane id=":r2_2_1" index="1" speed="9.72" length="24.07" width="3.50" shape="154.08,193.61 151.93,187.38 151.22,182.00 151.93,176.62 154.08,170.39"/>
    </edge>
    <edge id=":r2_4" function="internal">
        <lane id=":r2_4_0" index="0" speed="7.05" length="11.19" width="3.50" shape="142.20,176.75 144.91,176.34 147.18,175.13 149.00,173.10 150.37,170.25"/>
        <lane id=":r2_4_1" index="1" speed="8.66" length="16.41" width="3.50" shape="142.20,180.25 145.87,179.63 149.08,177.79 151.81,174.70 154.08,170.39"/>
    </edge>
    <edge id=":r3_0" function="internal">
        <lane id=":r3_0_0" index="0" speed="7.05" length="11.19" width="3.50" shape="187.25,142.20 187.66,144.91 188.87,147.18 190.90,149.00 193.75,150.37"/>
        <lane id=":r3_0_1" index="1" speed="8.66" length="16.41" width="3.50" shape="183.75,142.20 184.37,145.87 186.21,149.08 189.30,151.81 193.61,154.08"/>
    </edge>
    <edge id=":r3_2" function="internal">
        <lane id=":r3_2_0" index="0" speed="7.05" length="11.19" width="3.50" shape="170.25,150.37 173.10,149.00 175.13,147.18 176.34,144.91 176.75,142.20"/>
        <lane id=":r3_2_1" index="1" speed="7.72" length="13.59" width="3.50" shape="170.25,150.37 174.63,148.53 177.75,146.56 179.63,144.45 180.25,142.20"/>
    </edge>
    <edge id=":r3_4" function="internal">
        <lane id=":r3_4_0" index="0" speed="9.72" length="24.07" width="3.50" shape="170.25,150.37 176.58,148.49 182.00,147.87 187.42,148.49 193.75,150.37"/>
        <lane id=":r3_4_1" index="1" speed="9.72" length="24.07" width="3.50" shape="170.39,154.08 176.62,151.93 182.00,151.22 187.38,151.93 193.61,154.08"/>
    </edge>

    <edge id="a0_in" from="o0" to="r0" priority="1">
        <lane id="a0_in_0" index="0" speed="13.89" length="142.20" width="3.50" shape="364.00,187.25 221.80,187.25"/>
        <lane id="a0_in_1" index="1" speed="13.89" length="142.20" width="3.50" shape="364.00,183.75 221.80,183.75"/>
    </edge>
    <edge id="a0_out" from="r0" to="o0" priority="1">
        <lane id="a0_out_0" index="0" speed="13.89" length="142.20" width="3.50" shape="221.80,176.75 364.00,176.75"/>
        <lane id="a0_out_1" index="1" speed="13.89" length="142.20" width="3.50" shape="221.80,180.25 364.00,180.25"/>
    </edge>
    <edge id="a1_in" from="o1" to="r1" priority="1">
        <lane id="a1_in_0" index="0" speed="13.89" length="142.20" width="3.50" shape="176.75,364.00 176.75,221.80"/>
        <lane id="a1_in_1" index="1" speed="13.89" length="142.20" width="3.50" shape="180.25,364.00 180.25,221.80"/>
    </edge>
    <edge id="a1_out" from="r1" to="o1" priority="1">
        <lane id="a1_out_0" index="0" speed="13.89" length="142.20" width="3.50" shape="187.25,221.80 187.25,364.00"/>
        <lane id="a1_out_1" index="1" speed="13.89" length="142.20" width="3.50" shape="183.75,221.80 183.75,364.00"/>
    </edge>
    <edge id="a2_in" from="o2" to="r2" priority="1">
        <lane id="a2_in_0" index="0" speed="13.89" length="142.20" width="3.50" shape="0.00,176.75 142.20,176.75"/>
        <lane id="a2_in_1" index="1" speed="13.89" length="142.20" width="3.50" shape="0.00,180.25 142.20,180.25"/>
    </edge>
    <edge id="a2_out" from="r2" to="o2" priority="1">
        <lane id="a2_out_0" index="0" speed="13.89" length="142.20" width="3.50" shape="142.20,187.25 0.00,187.25"/>
        <lane id="a2_out_1" index="1" speed="13.89" length="142.20" width="3.50" shape="142.20,183.75 0.00,183.75"/>
    </edge>
    <edge id="a3_in" from="o3" to="r3" priority="1">
        <lane id="a3_in_0" index="0" speed="13.89" length="142.20" width="3.50" shape="187.25,0.00 187.25,142.20"/>
        <lane id="a3_in_1" index="1" speed="13.89" length="142.20" width="3.50" shape="183.75,0.00 183.75,142.20"/>
    </edge>
    <edge id="a3_out" from="r3" to="o3" priority="1">
        <lane id="a3_out_0" index="0" speed="13.89" length="142.20" width="3.50" shape="176.75,142.20 176.75,0.00"/>
        <lane id="a3_out_1" index="1" speed="13.89" length="142.20" width="3.50" shape="180.25,142.20 180.25,0.00"/>
    </edge>
    <edge id="ring0" from="r0" to="r1" priority="2" spreadType="center" shape="214.00,182.00 213.96,183.67 213.82,185.34 213.61,187.01 213.30,188.65 212.91,190.28 212.43,191.89 211.87,193.47 211.23,195.02 210.51,196.53 209.71,198.00 208.84,199.43 207.89,200.81 206.87,202.14 205.78,203.41 204.63,204.63 203.41,205.78 202.14,206.87 200.81,207.89 199.43,208.84 198.00,209.71 196.53,210.51 195.02,211.23 193.47,211.87 191.89,212.43 190.28,212.91 188.65,213.30 187.01,213.61 185.34,213.82 183.67,213.96 182.00,214.00">
        <lane id="ring0_0" index="0" speed="9.72" length="26.34" width="3.50" shape="213.63,193.75 213.50,194.10 212.83,195.73 212.07,197.33 211.23,198.87 210.31,200.38 209.31,201.84 208.23,203.24 207.08,204.58 205.87,205.87 204.58,207.08 203.24,208.23 201.84,209.31 200.38,210.31 198.87,211.23 197.33,212.07 195.73,212.83 194.10,213.50 193.75,213.63" changeLeft="authority" changeRight="authority"/>
        <lane id="ring0_1" index="1" speed="9.72" length="26.34" width="3.50" shape="209.92,193.61 209.63,194.31 208.95,195.73 208.19,197.13 207.37,198.48 206.47,199.78 205.51,201.04 204.48,202.24 203.39,203.39 202.24,204.48 201.04,205.51 199.78,206.47 198.48,207.37 197.13,208.19 195.73,208.95 194.31,209.63 193.61,209.92" changeLeft="authority" changeRight="authority"/>
    </edge>
    <edge id="ring1" from="r1" to="r2" priority="2" spreadType="center" shape="182.00,214.00 180.33,213.96 178.66,213.82 176.99,213.61 175.35,213.30 173.72,212.91 172.11,212.43 170.53,211.87 168.98,211.23 167.47,210.51 166.00,209.71 164.57,208.84 163.19,207.89 161.86,206.87 160.59,205.78 159.37,204.63 158.22,203.41 157.13,202.14 156.11,200.81 155.16,199.43 154.29,198.00 153.49,196.53 152.77,195.02 152.13,193.47 151.57,191.89 151.09,190.28 150.70,188.65 150.39,187.01 150.18,185.34 150.04,183.67 150.00,182.00">
        <lane id="ring1_0" index="0" speed="9.72" length="26.34" width="3.50" shape="170.25,213.63 169.90,213.50 168.27,212.83 166.67,212.07 165.13,211.23 163.62,210.31 162.16,209.31 160.76,208.23 159.42,207.08 158.13,205.87 156.92,204.58 155.77,203.24 154.69,201.84 153.69,200.38 152.77,198.87 151.93,197.33 151.17,195.73 150.50,194.10 150.37,193.75" changeLeft="authority" changeRight="authority"/>
        <lane id="ring1_1" index="1" speed="9.72" length="26.34" width="3.50" shape="170.39,209.92 169.69,209.63 168.27,208.95 166.87,208.19 165.52,207.37 164.22,206.47 162.96,205.51 161.76,204.48 160.61,203.39 159.52,202.24 158.49,201.04 157.53,199.78 156.63,198.48 155.81,197.13 155.05,195.73 154.37,194.31 154.08,193.61" changeLeft="authority" changeRight="authority"/>
    </edge>
    <edge id="ring2" from="r2" to="r3" priority="2" spreadType="center" shape="150.00,182.00 150.04,180.33 150.18,178.66 150.39,176.99 150.70,175.35 151.09,173.72 151.57,172.11 152.13,170.53 152.77,168.98 153.49,167.47 154.29,166.00 155.16,164.57 156.11,163.19 157.13,161.86 158.22,160.59 159.37,159.37 160.59,158.22 161.86,157.13 163.19,156.11 164.57,155.16 166.00,154.29 167.47,153.49 168.98,152.77 170.53,152.13 172.11,151.57 173.72,151.09 175.35,150.70 176.99,150.39 178.66,150.18 180.33,150.04 182.00,150.00">
        <lane id="ring2_0" index="0" speed="9.72" length="26.34" width="3.50" shape="150.37,170.25 150.50,169.90 151.17,168.27 151.93,166.67 152.77,165.13 153.69,163.62 154.69,162.16 155.77,160.76 156.92,159.42 158.13,158.13 159.42,156.92 160.76,155.77 162.16,154.69 163.62,153.69 165.13,152.77 166.67,151.93 168.27,151.17 169.90,150.50 170.25,150.37" changeLeft="authority" changeRight="authority"/>
        <lane id="ring2_1" index="1" speed="9.72" length="26.34" width="3.50" shape="154.08,170.39 154.37,169.69 155.05,168.27 155.81,166.87 156.63,165.52 157.53,164.22 158.49,162.96 159.52,161.76 160.61,160.61 161.76,159.52 162.96,158.49 164.22,157.53 165.52,156.63 166.87,155.81 168.27,155.05 169.69,154.37 170.39,154.08" changeLeft="authority" changeRight="authority"/>
    </edge>
    <edge id="ring3" from="r3" to="r0" priority="2" spreadType="center" shape="182.00,150.00 183.67,150.04 185.34,150.18 187.01,150.39 188.65,150.70 190.28,151.09 191.89,151.57 193.47,152.13 195.02,152.77 196.53,153.49 198.00,154.29 199.43,155.16 200.81,156.11 202.14,157.13 203.41,158.22 204.63,159.37 205.78,160.59 206.87,161.86 207.89,163.19 208.84,164.57 209.71,166.00 210.51,167.47 211.23,168.98 211.87,170.53 212.43,172.11 212.91,173.72 213.30,175.35 213.61,176.99 213.82,178.66 213.96,180.33 214.00,182.00">
        <lane id="ring3_0" index="0" speed="9.72" length="26.34" width="3.50" shape="193.75,150.37 194.10,150.50 195.73,151.17 197.33,151.93 198.87,152.77 200.38,153.69 201.84,154.69 203.24,155.77 204.58,156.92 205.87,158.13 207.08,159.42 208.23,160.76 209.31,162.16 210.31,163.62 211.23,165.13 212.07,166.67 212.83,168.27 213.50,169.90 213.63,170.25" changeLeft="authority" changeRight="authority"/>
        <lane id="ring3_1" index="1" speed="9.72" length="26.34" width="3.50" shape="193.61,154.08 194.31,154.37 195.73,155.05 197.13,155.81 198.48,156.63 199.78,157.53 201.04,158.49 202.24,159.52 203.39,160.61 204.48,161.76 205.51,162.96 206.47,164.22 207.37,165.52 208.19,166.87 208.95,168.27 209.63,169.69 209.92,170.39" changeLeft="authority" changeRight="authority"/>
    </edge>

    <junction id="o0" type="dead_end" x="364.00" y="182.00" incLanes="a0_out_0 a0_out_1" intLanes="" shape="364.00,182.00 364.00,175.00 364.00,182.00"/>
    <junction id="o1" type="dead_end" x="182.00" y="364.00" incLanes="a1_out_0 a1_out_1" intLanes="" shape="182.00,364.00 189.00,364.00 182.00,364.00"/>
    <junction id="o2" type="dead_end" x="0.00" y="182.00" incLanes="a2_out_0 a2_out_1" intLanes="" shape="0.00,182.00 0.00,189.00 0.00,182.00"/>
    <junction id="o3" type="dead_end" x="182.00" y="0.00" incLanes="a3_out_0 a3_out_1" intLanes="" shape="182.00,0.00 175.00,0.00 182.00,0.00"/>
    <junction id="r0" type="priority" x="214.00" y="182.00" incLanes="a0_in_0 a0_in_1 ring3_0 ring3_1" intLanes=":r0_0_0 :r0_0_1 :r0_2_0 :r0_2_1 :r0_4_0 :r0_4_1" shape="221.80,189.00 221.80,175.00 219.88,174.76 219.03,174.47 218.26,174.05 217.55,173.51 216.92,172.86 216.36,172.09 215.88,171.20 215.46,170.19 208.06,170.46 209.12,172.98 209.94,175.56 210.49,178.13 210.76,180.71 210.76,183.29 210.49,185.87 209.94,188.44 209.12,191.02 208.06,193.54 215.46,193.81 216.36,191.91 216.92,191.14 217.55,190.49 218.26,189.95 219.03,189.53 219.88,189.24 220.80,189.06" radius="5.00">
        <request index="0" response="010000" foes="010000" cont="0"/>
        <request index="1" response="110000" foes="110000" cont="0"/>
        <request index="2" response="000000" foes="000000" cont="0"/>
        <request index="3" response="000000" foes="000000" cont="0"/>
        <request index="4" response="000000" foes="000011" cont="0"/>
        <request index="5" response="000000" foes="000010" cont="0"/>
    </junction>
    <junction id="r1" type="priority" x="182.00" y="214.00" incLanes="a1_in_0 a1_in_1 ring0_0 ring0_1" intLanes=":r1_0_0 :r1_0_1 :r1_2_0 :r1_2_1 :r1_4_0 :r1_4_1" shape="175.00,221.80 189.00,221.80 189.24,219.88 189.53,219.03 189.95,218.26 190.49,217.55 191.14,216.92 191.91,216.36 192.80,215.88 193.81,215.46 193.54,208.06 191.02,209.12 188.44,209.94 185.87,210.49 183.29,210.76 180.71,210.76 178.13,210.49 175.56,209.94 172.98,209.12 170.46,208.06 170.19,215.46 172.09,216.36 172.86,216.92 173.51,217.55 174.05,218.26 174.47,219.03 174.76,219.88 174.94,220.80" radius="5.00">
        <request index="0" response="010000" foes="010000" cont="0"/>
        <request index="1" response="110000" foes="110000" cont="0"/>
        <request index="2" response="000000" foes="000000" cont="0"/>
        <request index="3" response="000000" foes="000000" cont="0"/>
        <request index="4" response="000000" foes="000011" cont="0"/>
        <request index="5" response="000000" foes="000010" cont="0"/>
    </junction>
    <junction id="r2" type="priority" x="150.00" y="182.00" incLanes="ring1_0 ring1_1 a2_in_0 a2_in_1" intLanes=":r2_0_0 :r2_0_1 :r2_2_0 :r2_2_1 :r2_4_0 :r2_4_1" shape="148.54,193.81 155.94,193.54 154.88,191.02 154.06,188.44 153.51,185.87 153.24,183.29 153.24,180.71 153.51,178.13 154.06,175.56 154.88,172.98 155.94,170.46 148.54,170.19 147.64,172.09 147.08,172.86 146.45,173.51 145.74,174.05 144.97,174.47 144.12,174.76 143.20,174.94 142.20,175.00 142.20,189.00 144.12,189.24 144.97,189.53 145.74,189.95 146.45,190.49 147.08,191.14 147.64,191.91 148.12,192.80" radius="5.00">
        <request index="0" response="000000" foes="000000" cont="0"/>
        <request index="1" response="000000" foes="000000" cont="0"/>
        <request index="2" response="000000" foes="110000" cont="0"/>
        <request index="3" response="000000" foes="100000" cont="0"/>
        <request index="4" response="000100" foes="000100" cont="0"/>
        <request index="5" response="001100" foes="001100" cont="0"/>
    </junction>
    <junction id="r3" type="priority" x="182.00" y="150.00" incLanes="a3_in_0 a3_in_1 ring2_0 ring2_1" intLanes=":r3_0_0 :r3_0_1 :r3_2_0 :r3_2_1 :r3_4_0 :r3_4_1" shape="193.54,155.94 193.81,148.54 191.91,147.64 191.14,147.08 190.49,146.45 189.95,145.74 189.53,144.97 189.24,144.12 189.06,143.20 189.00,142.20 175.00,142.20 174.76,144.12 174.47,144.97 174.05,145.74 173.51,146.45 172.86,147.08 172.09,147.64 171.20,148.12 170.19,148.54 170.46,155.94 172.98,154.88 175.56,154.06 178.13,153.51 180.71,153.24 183.29,153.24 185.87,153.51 188.44,154.06 191.02,154.88" radius="5.00">
        <request index="0" response="010000" foes="010000" cont="0"/>
        <request index="1" response="110000" foes="110000" cont="0"/>
        <request index="2" response="000000" foes="000000" cont="0"/>
        <request index="3" response="000000" foes="000000" cont="0"/>
        <request index="4" response="000000" foes="000011" cont="0"/>
        <request index="5" response="000000" foes="000010" cont="0"/>
    </junction>

    <connection from="a0_in" to="ring0" fromLane="0" toLane="0" via=":r0_0_0" dir="r" state="m" visibility="9.00"/>
    <connection from="a0_in" to="ring0" fromLane="1" toLane="1" via=":r0_0_1" dir="r" state="m" visibility="9.00"/>
    <connection from="a1_in" to="ring1" fromLane="0" toLane="0" via=":r1_0_0" dir="r" state="m" visibility="9.00"/>
    <connection from="a1_in" to="ring1" fromLane="1" toLane="1" via=":r1_0_1" dir="r" state="m" visibility="9.00"/>
    <connection from="a2_in" to="ring2" fromLane="0" toLane="0" via=":r2_4_0" dir="r" state="m" visibility="9.00"/>
    <connection from="a2_in" to="ring2" fromLane="1" toLane="1" via=":r2_4_1" dir="r" state="m" visibility="9.00"/>
    <connection from="a3_in" to="ring3" fromLane="0" toLane="0" via=":r3_0_0" dir="r" state="m" visibility="9.00"/>
    <connection from="a3_in" to="ring3" fromLane="1" toLane="1" via=":r3_0_1" dir="r" state="m" visibility="9.00"/>
    <connection from="ring0" to="a1_out" fromLane="0" toLane="0" via=":r1_2_0" dir="r" state="M"/>
    <connection from="ring0" to="a1_out" fromLane="0" toLane="1" via=":r1_2_1" dir="r" state="M"/>
    <connection from="ring0" to="ring1" fromLane="0" toLane="0" via=":r1_4_0" dir="s" state="M"/>
    <connection from="ring0" to="ring1" fromLane="1" toLane="1" via=":r1_4_1" dir="s" state="M"/>
    <connection from="ring1" to="a2_out" fromLane="0" toLane="0" via=":r2_0_0" dir="r" state="M"/>
    <connection from="ring1" to="a2_out" fromLane="0" toLane="1" via=":r2_0_1" dir="r" state="M"/>
    <connection from="ring1" to="ring2" fromLane="0" toLane="0" via=":r2_2_0" dir="s" state="M"/>
    <connection from="ring1" to="ring2" fromLane="1" toLane="1" via=":r2_2_1" dir="s" state="M"/>
    <connection from="ring2" to="a3_out" fromLane="0" toLane="0" via=":r3_2_0" dir="r" state="M"/>
    <connection from="ring2" to="a3_out" fromLane="0" toLane="1" via=":r3_2_1" dir="r" state="M"/>
    <connection from="ring2" to="ring3" fromLane="0" toLane="0" via=":r3_4_0" dir="s" state="M"/>
    <connection from="ring2" to="ring3" fromLane="1" toLane="1" via=":r3_4_1" dir="s" state="M"/>
    <connection from="ring3" to="a0_out" fromLane="0" toLane="0" via=":r0_2_0" dir="r" state="M"/>
    <connection from="ring3" to="a0_out" fromLane="0" toLane="1" via=":r0_2_1" dir="r" state="M"/>
    <connection from="ring3" to="ring0" fromLane="0" toLane="0" via=":r0_4_0" dir="s" state="M"/>
    <connection from="ring3" to="ring0" fromLane="1" toLane="1" via=":r0_4_1" dir="s" state="M"/>

    <connection from=":r0_0" to="ring0" fromLane="0" toLane="0" dir="r" state="M"/>
    <connection from=":r0_0" to="ring0" fromLane="1" toLane="1" dir="r" state="M"/>
    <connection from=":r0_2" to="a0_out" fromLane="0" toLane="0" dir="r" state="M"/>
    <connection from=":r0_2" to="a0_out" fromLane="1" toLane="1" dir="r" state="M"/>
    <connection from=":r0_4" to="ring0" fromLane="0" toLane="0" dir="s" state="M"/>
    <connection from=":r0_4" to="ring0" fromLane="1" toLane="1" dir="s" state="M"/>
    <connection from=":r1_0" to="ring1" fromLane="0" toLane="0" dir="r" state="M"/>
    <connection from=":r1_0" to="ring1" fromLane="1" toLane="1" dir="r" state="M"/>
    <connection from=":r1_2" to="a1_out" fromLane="0" toLane="0" dir="r" state="M"/>
    <connection from=":r1_2" to="a1_out" fromLane="1" toLane="1" dir="r" state="M"/>
    <connection from=":r1_4" to="ring1" fromLane="0" toLane="0" dir="s" state="M"/>
    <connection from=":r1_4" to="ring1" fromLane="1" toLane="1" dir="s" state="M"/>
    <connection from=":r2_0" to="a2_out" fromLane="0" toLane="0" dir="r" state="M"/>
    <connection from=":r2_0" to="a2_out" fromLane="1" toLane="1" dir="r" state="M"/>
    <connection from=":r2_2" to="ring2" fromLane="0" toLane="0" dir="s" state="M"/>
    <connection from=":r2_2" to="ring2" fromLane="1" toLane="1" dir="s" state="M"/>
    <connection from=":r2_4" to="ring2" fromLane="0" toLane="0" dir="r" state="M"/>
    <connection from=":r2_4" to="ring2" fromLane="1" toLane="1" dir="r" state="M"/>
    <connection from=":r3_0" to="ring3" fromLane="0" toLane="0" dir="r" state="M"/>
    <connection from=":r3_0" to="ring3" fromLane="1" toLane="1" dir="r" state="M"/>
    <connection from=":r3_2" to="a3_out" fromLane="0" toLane="0" dir="r" state="M"/>
    <connection from=":r3_2" to="a3_out" fromLane="1" toLane="1" dir="r" state="M"/>
    <connection from=":r3_4" to="ring3" fromLane="0" toLane="0" dir="s" state="M"/>
    <connection from=":r3_4" to="ring3" fromLane="1" toLane="1" dir="s" state="M"/>

    <roundabout nodes="r0 r1 r2 r3" edges="ring0 ring1 ring2 ring3"/>

</net>
