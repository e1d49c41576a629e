<?xml version='1.0' encoding='UTF-8'?>
<edges>
    <edge id="a0_in" from="o0" to="r0" numLanes="2" speed="13.89" width="3.50" priority="1" />
    <edge id="a0_out" from="r0" to="o0" numLanes="2" speed="13.89" width="3.50" priority="1" />
    <edge id="a1_in" from="o1" to="r1" numLanes="2" speed="13.89" width="3.50" priority="1" />
    <edge id="a1_out" from="r1" to="o1" numLanes="2" speed="13.89" width="3.50" priority="1" />
    <edge id="a2_in" from="o2" to="r2" numLanes="2" speed="13.89" width="3.50" priority="1" />
    <edge id="a2_out" from="r2" to="o2" numLanes="2" speed="13.89" width="3.50" priority="1" />
    <edge id="a3_in" from="o3" to="r3" numLanes="2" speed="13.89" width="3.50" priority="1" />
    <edge id="a3_out" from="r3" to="o3" numLanes="2" speed="13.89" width="3.50" priority="1" />
    <edge id="ring0" from="r0" to="r1" numLanes="2" speed="9.72" width="3.50" priority="2" spreadType="center" shape="32.00,0.00 31.96,1.67 31.82,3.34 31.61,5.01 31.30,6.65 30.91,8.28 30.43,9.89 29.87,11.47 29.23,13.02 28.51,14.53 27.71,16.00 26.84,17.43 25.89,18.81 24.87,20.14 23.78,21.41 22.63,22.63 21.41,23.78 20.14,24.87 18.81,25.89 17.43,26.84 16.00,27.71 14.53,28.51 13.02,29.23 11.47,29.87 9.89,30.43 8.28,30.91 6.65,31.30 5.01,31.61 3.34,31.82 1.67,31.96 0.00,32.00">
        <lane index="0" changeLeft="authority" changeRight="authority" />
        <lane index="1" changeLeft="authority" changeRight="authority" />
    </edge>
    <edge id="ring1" from="r1" to="r2" numLanes="2" speed="9.72" width="3.50" priority="2" spreadType="center" shape="0.00,32.00 -1.67,31.96 -3.34,31.82 -5.01,31.61 -6.65,31.30 -8.28,30.91 -9.89,30.43 -11.47,29.87 -13.02,29.23 -14.53,28.51 -16.00,27.71 -17.43,26.84 -18.81,25.89 -20.14,24.87 -21.41,23.78 -22.63,22.63 -23.78,21.41 -24.87,20.14 -25.89,18.81 -26.84,17.43 -27.71,16.00 -28.51,14.53 -29.23,13.02 -29.87,11.47 -30.43,9.89 -30.91,8.28 -31.30,6.65 -31.61,5.01 -31.82,3.34 -31.96,1.67 -32.00,0.00">
        <lane index="0" changeLeft="authority" changeRight="authority" />
        <lane index="1" changeLeft="authority" changeRight="authority" />
    </edge>
    <edge id="ring2" from="r2" to="r3" numLanes="2" speed="9.72" width="3.50" priority="2" spreadType="center" shape="-32.00,0.00 -31.96,-1.67 -31.82,-3.34 -31.61,-5.01 -31.30,-6.65 -30.91,-8.28 -30.43,-9.89 -29.87,-11.47 -29.23,-13.02 -28.51,-14.53 -27.71,-16.00 -26.84,-17.43 -25.89,-18.81 -24.87,-20.14 -23.78,-21.41 -22.63,-22.63 -21.41,-23.78 -20.14,-24.87 -18.81,-25.89 -17.43,-26.84 -16.00,-27.71 -14.53,-28.51 -13.02,-29.23 -11.47,-29.87 -9.89,-30.43 -8.28,-30.91 -6.65,-31.30 -5.01,-31.61 -3.34,-31.82 -1.67,-31.96 -0.00,-32.00">
        <lane index="0" changeLeft="authority" changeRight="authority" />
        <lane index="1" changeLeft="authority" changeRight="authority" />
    </edge>
    <edge id="ring3" from="r3" to="r0" numLanes="2" speed="9.72" width="3.50" priority="2" spreadType="center" shape="-0.00,-32.00 1.67,-31.96 3.34,-31.82 5.01,-31.61 6.65,-31.30 8.28,-30.91 9.89,-30.43 11.47,-29.87 13.02,-29.23 14.53,-28.51 16.00,-27.71 17.43,-26.84 18.81,-25.89 20.14,-24.87 21.41,-23.78 22.63,-22.63 23.78,-21.41 24.87,-20.14 25.89,-18.81 26.84,-17.43 27.71,-16.00 28.51,-14.53 29.23,-13.02 29.87,-11.47 30.43,-9.89 30.91,-8.28 31.30,-6.65 31.61,-5.01 31.82,-3.34 31.96,-1.67 32.00,-0.00">
        <lane index="0" changeLeft="authority" changeRight="authority" />
        <lane index="1" changeLeft="authority" changeRight="authority" />
    </edge>
    <roundabout nodes="r0 r1 r2 r3" edges="ring0 ring1 ring2 ring3" />
</edges>
