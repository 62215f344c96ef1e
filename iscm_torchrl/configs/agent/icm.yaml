# ICM: vision-only curiosity.
name: icm
curiosity: icm
beta: 0.5
eps: 1.0
