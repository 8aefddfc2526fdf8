# Lever 3's counterexample: dagger.yaml with the teacher `field` (the optimal move of the full map's distance
# field, which knows walls the agent never sensed). Measured (strict, held-apart Moving AI maps, 500 dao /
# 350 maze-8 / 350 random-25 problems): 73 / 14 / 7 % (before DAgger: 79 / 27 / 25 %). Agent success on the
# round's training problems fell 49.7, 42.1, 37.6, 35.5 %. 586 s here (load about 10).
base: dagger.yaml
name: dagger-field
dagger:
  teacher: field
