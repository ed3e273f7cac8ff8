window.onload = function () {
  var imgs = document.images, broken = 0;
  for (var i = 0; i < imgs.length; i++) {
    if (!imgs[i].complete || imgs[i].naturalWidth === 0) { broken++; }
  }
  document.getElementById("image-check").textContent =
    "image-check: images=" + imgs.length + " broken=" + broken;
};
