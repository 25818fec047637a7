format: edge.samples/1
generator: edge.synth/1
regenerate: edge-bench synth --samples --out recordings
total_bytes: 47335065
samples:
- folder: static_book
  params: {name: static_book, preset: 752x480, frames: 120, rate_hz: 20.0, seed: 0, baseline_m: 0.12, fx: null, noise_sigma: 1.5, psf_sigma: 0.8, still_fraction: 0.35}
  encoding: jpeg
  jpeg_quality: 72
  bytes: 3587686
  files: {calibration.yaml: 8ef78a809c9c8c02c510ad9a233cf9b1bbbb73a7c24d189cf6e46eed97682959, frames.bin: 96746d1fb7345f338a129a731aa30e6b82709954a222eb0f3901a214b9e057dd, frames.csv: ada53b56c7cf0ff5dc2e80ff1a5d6de84f1cce1bec0be2da5369559bc5c3a5f6, groundtruth.txt: 3522e04922176f9d85e68d5e40ff57c2676cf9c47c7b3dd089c38b0c68ed61fe, masks.bin: 07a2fff42a77398ad612e0309baf84baebc1052bc5b60f68114d1bb6251cdc20, masks.csv: ac154552fc21fc7e7c4392c38bf234e59b3b7c7033e09afa2786de24306c0888, recording.yaml: d2505a6dc216ce799cf4c81ea85bc39d98087608e65678c7c4615cc3a885410d}
  sizes: {calibration.yaml: 394, frames.bin: 3554269, frames.csv: 2946, groundtruth.txt: 11732, masks.bin: 14880, masks.csv: 2416, recording.yaml: 1049}
- folder: easy_dragon
  params: {name: easy_dragon, preset: 752x480, frames: 120, rate_hz: 20.0, seed: 0, baseline_m: 0.12, fx: null, noise_sigma: 1.5, psf_sigma: 0.8, still_fraction: 0.35}
  encoding: jpeg
  jpeg_quality: 72
  bytes: 3249711
  files: {calibration.yaml: 8ef78a809c9c8c02c510ad9a233cf9b1bbbb73a7c24d189cf6e46eed97682959, frames.bin: 2be6b8fef4ebe294a688a875374a96ae2c145f4386abb587855cf5abbe0845dc, frames.csv: 0994bf5cdffbd936e37491645fc9d20e260f0cc10a2f798118a2a4b89c5a2e19, groundtruth.txt: 5b5e18329aef6bc91bdb3ed4ba045c05e844137deaebe3c1495247f7143d3747, masks.bin: b12d75ab2536302fd2003a2c7bba7b90ec7ee72f6d2897d996459539d24a07e1, masks.csv: ed8f0bf5cb9bd8d884b4525b75dc2df1e58c16c37e0bee7b6ef4cc601e4fb0f2, recording.yaml: 2993461396fdca8bbb033526400cb3d0dd222527fc5b27888f3f66bd7c988b62}
  sizes: {calibration.yaml: 394, frames.bin: 3196740, frames.csv: 2943, groundtruth.txt: 11726, masks.bin: 34395, masks.csv: 2461, recording.yaml: 1052}
- folder: easy_dromedary
  params: {name: easy_dromedary, preset: 752x480, frames: 120, rate_hz: 20.0, seed: 0, baseline_m: 0.12, fx: null, noise_sigma: 1.5, psf_sigma: 0.8, still_fraction: 0.35}
  encoding: jpeg
  jpeg_quality: 72
  bytes: 3270080
  files: {calibration.yaml: 8ef78a809c9c8c02c510ad9a233cf9b1bbbb73a7c24d189cf6e46eed97682959, frames.bin: c8673730825812d78eab498b0ef1fcb274329426703ba4d2ada9351a8d4de01d, frames.csv: 54fccae4a5eb2adec95693032451f571d69824dce6dea0fed2458dc9a464a294, groundtruth.txt: 5b5e18329aef6bc91bdb3ed4ba045c05e844137deaebe3c1495247f7143d3747, masks.bin: 9e841cd95a068627fd915b10a9852474398e9b3307a99660f09e32039cf1b56f, masks.csv: d0c92b9d714acff2f56d998623b2967af286148abfc9a354835b1579564467a0, recording.yaml: c3645141593ad57f1fa4954b54f63f78020fd3bf6abfb3aef5b5b78bb36f89a8}
  sizes: {calibration.yaml: 394, frames.bin: 3221279, frames.csv: 2943, groundtruth.txt: 11726, masks.bin: 30224, masks.csv: 2456, recording.yaml: 1058}
- folder: easy_car
  params: {name: easy_car, preset: 752x480, frames: 120, rate_hz: 20.0, seed: 0, baseline_m: 0.12, fx: null, noise_sigma: 1.5, psf_sigma: 0.8, still_fraction: 0.35}
  encoding: jpeg
  jpeg_quality: 72
  bytes: 3284865
  files: {calibration.yaml: 8ef78a809c9c8c02c510ad9a233cf9b1bbbb73a7c24d189cf6e46eed97682959, frames.bin: efb2cdcdc0a83cb175e348bb309d9aa564fad6e19be97c535662e41cca566210, frames.csv: 54fe42b9b21ee5495e580a63e37167cd4f782b7d1c1de8497e5c5e15d405fd76, groundtruth.txt: 5b5e18329aef6bc91bdb3ed4ba045c05e844137deaebe3c1495247f7143d3747, masks.bin: 74cd604df280c47825ceaabe423ec1781f75d7697cb3a9487c97468affd65bad, masks.csv: 5875a81a43c8b437a9cfcce9b85c7670c2e9ec215f99f5292b03e963e8fd5fb5, recording.yaml: 01b8bc0972a84431ec1fc025e52e77d82d349a627de665bebf52fb8fa31427a5}
  sizes: {calibration.yaml: 394, frames.bin: 3237775, frames.csv: 2943, groundtruth.txt: 11726, masks.bin: 28526, masks.csv: 2455, recording.yaml: 1046}
- folder: hard_dragon
  params: {name: hard_dragon, preset: 752x480, frames: 120, rate_hz: 20.0, seed: 0, baseline_m: 0.12, fx: null, noise_sigma: 1.5, psf_sigma: 0.8, still_fraction: 0.35}
  encoding: jpeg
  jpeg_quality: 72
  bytes: 5016141
  files: {calibration.yaml: 8ef78a809c9c8c02c510ad9a233cf9b1bbbb73a7c24d189cf6e46eed97682959, frames.bin: d1190ee8ea84648a13a757e06d475e5dd3bbb4e2242d5f86c478030e2a1bb7c0, frames.csv: acae8dedc4a19b81b16e76a35a88eb8a87eaa7d406653744e2e2473d2980a88b, groundtruth.txt: 084718a456e0795f1e231c0f8934376e5b29319161457ca491907d5555c413c7, masks.bin: 6506e83522e27f208f4cc3256dee992afb90229f9011341cffb3d0ebbea6d12c, masks.csv: cffbf951ae029aac3e8392e0de5ffe7e5d11980ebc0d77adea9d915d363831c5, recording.yaml: 664d94c925576f5b144809793b9d2859c9a81571f7b9d1cfa517abb150ed6bf7}
  sizes: {calibration.yaml: 394, frames.bin: 4844713, frames.csv: 2957, groundtruth.txt: 11745, masks.bin: 152630, masks.csv: 2650, recording.yaml: 1052}
- folder: hard_dromedary
  params: {name: hard_dromedary, preset: 752x480, frames: 120, rate_hz: 20.0, seed: 0, baseline_m: 0.12, fx: null, noise_sigma: 1.5, psf_sigma: 0.8, still_fraction: 0.35}
  encoding: jpeg
  jpeg_quality: 72
  bytes: 4024162
  files: {calibration.yaml: 8ef78a809c9c8c02c510ad9a233cf9b1bbbb73a7c24d189cf6e46eed97682959, frames.bin: 4ad74f2354710ddc29ea1cf4b00de57afd326ef4c7735662a3e4acb3aa419166, frames.csv: 763e333b8b711de96e52b97caa78883e74c5629bf6ca4b2e6b63bd432e376ad3, groundtruth.txt: 084718a456e0795f1e231c0f8934376e5b29319161457ca491907d5555c413c7, masks.bin: 8114433de95ca210cc271275427074a2e13e3dbbbc9059966dd44e461dbd4856, masks.csv: 71ff1682dc964e5f877b68d3bfd4e61d6f6616d1126ceeebcb228744149e8bf1, recording.yaml: 78d5db44bb22bf0b17edd77de38ec2aa9bd8714cb04eaaad602cdd6142e34081}
  sizes: {calibration.yaml: 394, frames.bin: 3904861, frames.csv: 2948, groundtruth.txt: 11745, masks.bin: 100626, masks.csv: 2530, recording.yaml: 1058}
- folder: hard_car
  params: {name: hard_car, preset: 752x480, frames: 120, rate_hz: 20.0, seed: 0, baseline_m: 0.12, fx: null, noise_sigma: 1.5, psf_sigma: 0.8, still_fraction: 0.35}
  encoding: jpeg
  jpeg_quality: 72
  bytes: 5185773
  files: {calibration.yaml: 8ef78a809c9c8c02c510ad9a233cf9b1bbbb73a7c24d189cf6e46eed97682959, frames.bin: fc8024ff5accfc1cfd6192d2226dee75d54b3ff25e6cd12e1d402b751588dab9, frames.csv: b0d1ee6b6b3c1a1cfd9cc5c0f2458449f3454ccee2ed384ab456c2e7d63c8be7, groundtruth.txt: 084718a456e0795f1e231c0f8934376e5b29319161457ca491907d5555c413c7, masks.bin: dbcbd68626ccbc173af57b6bc5f3b30548ccfce0ff7d5555e7ae1e4a577660fb, masks.csv: 8edd07d08c63f11c94000e22cce4eaa74ecfb9b10597c1a5e1e802d1398f95a5, recording.yaml: 78d776446d7ada2396f024d177f72f9b554b97fa9b54f8f989d9b268d7d9b643}
  sizes: {calibration.yaml: 394, frames.bin: 5077377, frames.csv: 2956, groundtruth.txt: 11745, masks.bin: 89765, masks.csv: 2490, recording.yaml: 1046}
- folder: veryhard_dragon
  params: {name: veryhard_dragon, preset: 752x480, frames: 120, rate_hz: 20.0, seed: 0, baseline_m: 0.12, fx: null, noise_sigma: 1.5, psf_sigma: 0.8, still_fraction: 0.35}
  encoding: jpeg
  jpeg_quality: 72
  bytes: 5345141
  files: {calibration.yaml: 8ef78a809c9c8c02c510ad9a233cf9b1bbbb73a7c24d189cf6e46eed97682959, frames.bin: a1042bc4c5d67c1581c8e9a09f4cfc95189041aeb87132950dbb2622294462a5, frames.csv: 53a626c4197553836af8561197c00e30704bd865a106d0c15681b636b60cac28, groundtruth.txt: 117a20a1c0ad959d9143da20d6ee5b01d3e7ae7403880b1499dc6af501aa161a, masks.bin: d8e0af2f134f5ce1d44d7b074fe6b8aef9af1384f791ffa7ebd9611ceae79de6, masks.csv: 03be031a44a62804d375a383759c267bfd61199a496810f2c6c8e05ff1fc47b4, recording.yaml: cedb044efd9f069f7b264b1876d25cb7a56a1eaf02770f75b3ae7fa1bbfd77db}
  sizes: {calibration.yaml: 394, frames.bin: 5192298, frames.csv: 2957, groundtruth.txt: 11718, masks.bin: 134051, masks.csv: 2619, recording.yaml: 1104}
- folder: veryhard_dromedary
  params: {name: veryhard_dromedary, preset: 752x480, frames: 120, rate_hz: 20.0, seed: 0, baseline_m: 0.12, fx: null, noise_sigma: 1.5, psf_sigma: 0.8, still_fraction: 0.35}
  encoding: jpeg
  jpeg_quality: 72
  bytes: 4189468
  files: {calibration.yaml: 8ef78a809c9c8c02c510ad9a233cf9b1bbbb73a7c24d189cf6e46eed97682959, frames.bin: f2475eca1b30711e2bfec87c1f6bcd66416f7f20b6174bd0bd7db491b9e8b7bf, frames.csv: 1127f88b23164efb96c557c34e1e786852f8b0eadf7ce8d418d001cade118071, groundtruth.txt: 117a20a1c0ad959d9143da20d6ee5b01d3e7ae7403880b1499dc6af501aa161a, masks.bin: 9fba78178c14743f421963d1e5fdd73da73a22e162d28056712290fe504c1b4d, masks.csv: d5e3b6e043393683baaa056db92aaab6c2bb04ece426f842ee7ad8beb0d9f118, recording.yaml: 7275439ff5e66daaeaa86ec278553102c07fe72f6fde8ce862537a82f2f9b9e4}
  sizes: {calibration.yaml: 394, frames.bin: 4094147, frames.csv: 2951, groundtruth.txt: 11718, masks.bin: 76662, masks.csv: 2486, recording.yaml: 1110}
- folder: veryhard_car
  params: {name: veryhard_car, preset: 752x480, frames: 120, rate_hz: 20.0, seed: 0, baseline_m: 0.12, fx: null, noise_sigma: 1.5, psf_sigma: 0.8, still_fraction: 0.35}
  encoding: jpeg
  jpeg_quality: 72
  bytes: 4994562
  files: {calibration.yaml: 8ef78a809c9c8c02c510ad9a233cf9b1bbbb73a7c24d189cf6e46eed97682959, frames.bin: bba0d6c266266f9c1db8ea6e46512fce132e7228ace646fcf5627af7d81029cf, frames.csv: 34fbb8aa188a737d4073771586315b4b841f5365ce03b12627eb2c20ac96d00f, groundtruth.txt: 117a20a1c0ad959d9143da20d6ee5b01d3e7ae7403880b1499dc6af501aa161a, masks.bin: 52544987a0043331cebe59d998d7b9cff53ddd94620b913990e4b8b1e3de2865, masks.csv: 561ae731c54589650ff2defc9e389bed1619e62030ab03adbfb50f72879c2227, recording.yaml: e357d9bf40a23c88ba5512226e82e1041a82fe138e1dcf6ff4d769905ce4777e}
  sizes: {calibration.yaml: 394, frames.bin: 4917377, frames.csv: 2956, groundtruth.txt: 11718, masks.bin: 58532, masks.csv: 2487, recording.yaml: 1098}
- folder: staticcam_dragon
  params: {name: staticcam_dragon, preset: 752x480, frames: 120, rate_hz: 20.0, seed: 0, baseline_m: 0.12, fx: null, noise_sigma: 1.5, psf_sigma: 0.8, still_fraction: 0.35}
  encoding: jpeg
  jpeg_quality: 72
  bytes: 5187476
  files: {calibration.yaml: 8ef78a809c9c8c02c510ad9a233cf9b1bbbb73a7c24d189cf6e46eed97682959, frames.bin: 5779395823dd4f30cdcf9f2c15b3ee728484d1bd6e2f288c34f97315193de602, frames.csv: de38097d4f5ab6b887610d582f936914af4d06800ecd28d7db561e2891323f61, groundtruth.txt: b5af3cd344e04e22d9c6d58823149e41a0e881bfa31cf00fb007d351f82213ab, masks.bin: c5783d596dacbbfe8d683c905d1b3d9c903ee716ca6ba8e6e769fc0504f3528a, masks.csv: 1c22de4b3eefc4f13616adf96390fc8354f7e05f275dbcea6553c23b0eae4dca, recording.yaml: fd7c51e78f9ec06a56df77b5d6f7a0abcf66314f41d70dd937438d7b59e27c9b}
  sizes: {calibration.yaml: 394, frames.bin: 5011401, frames.csv: 2957, groundtruth.txt: 11520, masks.bin: 157480, masks.csv: 2662, recording.yaml: 1062}
