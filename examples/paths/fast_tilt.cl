PARTNO/FAST_TILT
$$ a fast tilting move: the forces and the limb speeds limit the feed
UNITS/MM
MULTAX/ON
FEDRAT/12000,MMPM
GOTO/0,0,0,0,0,1
GOTO/40,0,0,0.3,0,0.95
GOTO/80,30,0,0.1,0.35,0.93
GOTO/100,0,0,0,0,1
FINI
