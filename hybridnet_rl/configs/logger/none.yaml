backends: []
project: hybridnet-rl
offline: null
