<?xml version='1.0' encoding='UTF-8'?>
<routes>
    <vTypeDistribution id="mixed">
        <vType id="car" probability="0.55" length="4.5" width="1.8" accel="2.6" decel="4.5" maxSpeed="50" sigma="0.5" tau="1" minGap="2.5" speedFactor="normc(1,0.1,0.8,1.2)" vClass="passenger" guiShape="passenger" />
        <vType id="compact" probability="0.2" length="3.8" width="1.7" accel="2.9" decel="4.8" maxSpeed="45" sigma="0.6" tau="1" minGap="2.5" speedFactor="normc(1,0.1,0.8,1.2)" vClass="passenger" guiShape="passenger" />
        <vType id="suv" probability="0.13" length="5" width="1.95" accel="2.3" decel="4.5" maxSpeed="50" sigma="0.4" tau="1" minGap="2.5" speedFactor="normc(1,0.1,0.8,1.2)" vClass="passenger" guiShape="passenger" />
        <vType id="van" probability="0.08" length="6" width="2.1" accel="1.8" decel="4" maxSpeed="40" sigma="0.5" tau="1" minGap="2.5" speedFactor="normc(1,0.1,0.8,1.2)" vClass="delivery" guiShape="delivery" />
        <vType id="truck" probability="0.04" length="10" width="2.5" accel="1.2" decel="3.5" maxSpeed="30" sigma="0.3" tau="1.5" minGap="2.5" speedFactor="normc(1,0.1,0.8,1.2)" vClass="truck" guiShape="truck" />
    </vTypeDistribution>
    <route id="r_0_1" edges="a2_in ring2 a3_out" />
    <route id="r_0_2" edges="a2_in ring2 ring3 a0_out" />
    <route id="r_0_3" edges="a2_in ring2 ring3 ring0 a1_out" />
    <route id="r_1_0" edges="a3_in ring3 ring0 ring1 a2_out" />
    <route id="r_1_2" edges="a3_in ring3 a0_out" />
    <route id="r_1_3" edges="a3_in ring3 ring0 a1_out" />
    <route id="r_2_0" edges="a0_in ring0 ring1 a2_out" />
    <route id="r_2_1" edges="a0_in ring0 ring1 ring2 a3_out" />
    <route id="r_2_3" edges="a0_in ring0 a1_out" />
    <route id="r_3_0" edges="a1_in ring1 a2_out" />
    <route id="r_3_1" edges="a1_in ring1 ring2 a3_out" />
    <route id="r_3_2" edges="a1_in ring1 ring2 ring3 a0_out" />
    <flow id="f_0_1" type="mixed" route="r_0_1" begin="0" end="86400" period="exp(0.013889)" departLane="best" departSpeed="desired" departPos="base" />
    <flow id="f_0_2" type="mixed" route="r_0_2" begin="0" end="86400" period="exp(0.013889)" departLane="best" departSpeed="desired" departPos="base" />
    <flow id="f_0_3" type="mixed" route="r_0_3" begin="0" end="86400" period="exp(0.013889)" departLane="best" departSpeed="desired" departPos="base" />
    <flow id="f_1_0" type="mixed" route="r_1_0" begin="0" end="86400" period="exp(0.013889)" departLane="best" departSpeed="desired" departPos="base" />
    <flow id="f_1_2" type="mixed" route="r_1_2" begin="0" end="86400" period="exp(0.013889)" departLane="best" departSpeed="desired" departPos="base" />
    <flow id="f_1_3" type="mixed" route="r_1_3" begin="0" end="86400" period="exp(0.013889)" departLane="best" departSpeed="desired" departPos="base" />
    <flow id="f_2_0" type="mixed" route="r_2_0" begin="0" end="86400" period="exp(0.013889)" departLane="best" departSpeed="desired" departPos="base" />
    <flow id="f_2_1" type="mixed" route="r_2_1" begin="0" end="86400" period="exp(0.013889)" departLane="best" departSpeed="desired" departPos="base" />
    <flow id="f_2_3" type="mixed" route="r_2_3" begin="0" end="86400" period="exp(0.013889)" departLane="best" departSpeed="desired" departPos="base" />
    <flow id="f_3_0" type="mixed" route="r_3_0" begin="0" end="86400" period="exp(0.013889)" departLane="best" departSpeed="desired" departPos="base" />
    <flow id="f_3_1" type="mixed" route="r_3_1" begin="0" end="86400" period="exp(0.013889)" departLane="best" departSpeed="desired" departPos="base" />
    <flow id="f_3_2" type="mixed" route="r_3_2" begin="0" end="86400" period="exp(0.013889)" departLane="best" departSpeed="desired" departPos="base" />
</routes>
